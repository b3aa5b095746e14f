"""The benchmarks of the hot paths (``run``, what ``segfly bench`` runs) and the scale bench (``scale``)."""
