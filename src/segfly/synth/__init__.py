"""The embedded default data source: a procedural world flown by RGB and thermal cameras."""

from .generate import SynthConfig, generate_survey

__all__ = ["SynthConfig", "generate_survey"]
