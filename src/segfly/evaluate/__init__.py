"""Measurement against synthetic truth and reference data: the only code that reads ``segfly.synth``'s truth
(an import-linter contract in pyproject.toml keeps the steps from importing it)."""
