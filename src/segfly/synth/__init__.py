"""The embedded default data source: a procedural world flown by RGB and thermal cameras."""

__all__ = ["SynthConfig", "generate_survey"]


def __getattr__(name):
    # Loaded when first asked for: the generator imports the renderer (open3d, a second of start-up) and the
    # settings the camera model (numba), so that the truth readers (the annotation jobs) start without either.
    if name == "generate_survey":
        from segfly.synth.generate import generate_survey

        return generate_survey
    if name == "SynthConfig":
        from segfly.synth.config import SynthConfig

        return SynthConfig
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
