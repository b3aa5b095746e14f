"""The warp sweep's cases (``registration.warp_sweep``): which thermal lenses and tilts, and each case's synthetic
settings. Apart from the measurement (warp_sweep.py): the Snakefile names the cases at every start."""

from __future__ import annotations

import dataclasses

from segfly.synth import SynthConfig


@dataclasses.dataclass(frozen=True)
class SweepSettings:
    """The cases (every k1 with every tilt) and the size of each case's survey."""

    k1: tuple[float, ...] = (-0.05, -0.15, -0.30)
    tilt_deg: tuple[float, ...] = (0.0, 10.0, 20.0)
    size_m: float = 40.0
    altitude_m: int = 30
    frames: int = 8  # thermal frames scored per case
    seed: int = 5

    @classmethod
    def from_dict(cls, values: dict) -> SweepSettings:
        """From the workflow config's ``registration.warp_sweep`` (lists for the tuples)."""
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})

    def cases(self) -> dict[str, tuple[float, float]]:
        """Case name (a file name) -> (k1, tilt_deg)."""
        return {case_name(k1, tilt): (k1, tilt) for k1 in self.k1 for tilt in self.tilt_deg}


def case_name(k1: float, tilt_deg: float) -> str:
    return f"k1_{k1:+.2f}_tilt_{tilt_deg:g}"


def case_config(synthetic: dict, k1: float, tilt_deg: float, settings: SweepSettings) -> SynthConfig:
    """The workflow's synthetic settings (``synthetic`` less its per-scene overrides) for one case."""
    base = {k: v for k, v in synthetic.items() if k != "scenes"}
    thermal = {**SynthConfig().thermal_camera, **base.get("thermal_camera", {}), "k1": float(k1)}
    return SynthConfig.from_dict(
        {
            **base,
            "thermal": True,
            "seed": settings.seed,
            "size_m": settings.size_m,
            "altitudes_m": [settings.altitude_m],
            "tilt_deg": float(tilt_deg),
            "thermal_camera": thermal,
        }
    )
