"""The embedded default data source: a procedural world flown by RGB and thermal cameras."""

from .config import SynthConfig

__all__ = ["SynthConfig", "generate_survey"]


def __getattr__(name):
    # The generator imports the renderer (open3d, a second of start-up): loaded when first asked for, so that
    # the settings and the truth readers (the Snakefile, the annotation jobs) start without it.
    if name == "generate_survey":
        from .generate import generate_survey

        return generate_survey
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
