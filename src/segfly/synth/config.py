"""The settings of a synthetic survey (config.yaml ``synthetic``), apart from the renderer: the Snakefile reads
them at every start, and a settings object must not cost the renderer's imports (open3d)."""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field

import numpy as np

from segfly.base.camera import Camera, camera_problems, finite_number
from segfly.base.config import ConfigError
from segfly.synth.flight import plan_size

# The numeric settings' bounds, in JSON Schema's words: the schema's synthetic fields state the same
# (tests/base/test_config.py holds them equal), and they check the command line's --set and --config too.
BOUNDS = {
    "size_m": {"exclusiveMinimum": 0, "maximum": 20000},
    "margin_m": {"minimum": 0},
    "forward_overlap": {"minimum": 0, "exclusiveMaximum": 1},
    "side_overlap": {"minimum": 0, "exclusiveMaximum": 1},
    "speed_mps": {"exclusiveMinimum": 0},
    "tilt_deg": {"minimum": 0, "maximum": 45},
    "attitude_jitter_deg": {"minimum": 0},
    "rgb_pose_noise_m": {"minimum": 0},
    "rgb_pose_noise_deg": {"minimum": 0},
    "gnss_bias_m": {"minimum": 0},
    "gnss_drift_s": {"exclusiveMinimum": 0},
    "gnss_jitter_m": {"minimum": 0},
    "heading_error_deg": {"minimum": 0},
    "thermal_pose_noise_m": {"minimum": 0},
    "thermal_pose_noise_deg": {"minimum": 0},
    "jpeg_quality": {"minimum": 1, "maximum": 100},
}
ALTITUDE_BOUNDS = {"exclusiveMinimum": 0, "maximum": 5000}  # each of altitudes_m
VECTORS = {"thermal_lever_arm_m": 3, "thermal_boresight_deg": 3, "origin_wgs84": 3}  # lists of so many numbers
MAX_FRAMES = 100_000  # a plan beyond this is a mistake (SegFly's scenes have about 1,750 frames); it would fill memory


def _bound_problem(value: float, bounds: dict) -> str | None:
    tests = {
        "minimum": (lambda v, b: v >= b, ">="),
        "exclusiveMinimum": (lambda v, b: v > b, ">"),
        "maximum": (lambda v, b: v <= b, "<="),
        "exclusiveMaximum": (lambda v, b: v < b, "<"),
    }
    failed = [f"{sign} {bounds[k]:g}" for k, (ok, sign) in tests.items() if k in bounds and not ok(value, bounds[k])]
    return f"{value:g} must be {' and '.join(failed)}" if failed else None


def _value_problem(name: str, value, hint) -> str | None:
    """Why ``value`` cannot be setting ``name`` (annotated ``hint``), or None."""
    if name in ("rgb_camera", "thermal_camera"):
        found = camera_problems(value)
        return "; ".join(found) if found else None
    if name == "altitudes_m":
        if not isinstance(value, list) or not value:
            return f"{value!r} must be a list of one or more altitudes (m)"
        found = [_number_problem(v, ALTITUDE_BOUNDS) for v in value]
        return next((f"altitude {p}" for p in found if p), None)
    if name in VECTORS:
        if not isinstance(value, list) or len(value) != VECTORS[name]:
            return f"{value!r} must be a list of {VECTORS[name]} numbers"
        return next((p for p in (_number_problem(v, {}) for v in value) if p), None)
    if name == "gnss":
        return None if value in ("rtk", "consumer") else f"{value!r} is not rtk or consumer"
    if name == "dji_model":
        from segfly.inputs.dji.cameras import load_table

        known = sorted(m for m, c in load_table().items() if {"rgb", "thermal"} <= set(c))
        return None if value in known else f"{value!r} is not an RGB-T model of the camera table ({', '.join(known)})"
    if hint is bool:
        return None if isinstance(value, bool) else f"{value!r} is not true or false"
    if value is None and name == "margin_m":
        return None
    if hint is int and not (isinstance(value, int) and not isinstance(value, bool)):
        return f"{value!r} is not a whole number"
    return _number_problem(value, BOUNDS.get(name, {}))


def _number_problem(value, bounds: dict) -> str | None:
    number = finite_number(value)
    if number is None:
        return f"{value!r} is not a finite number"
    return _bound_problem(number, bounds)


@dataclass
class SynthConfig:
    """Everything that shapes a synthetic survey. Defaults: a 150 m scene flown at 30/40/50 m."""

    seed: int = 1
    thermal: bool = False
    size_m: float = 150.0
    margin_m: float | None = None  # ground beyond the flown area; None: enough for every view
    altitudes_m: list = field(default_factory=lambda: [30, 40, 50])
    forward_overlap: float = 0.8
    side_overlap: float = 0.7
    speed_mps: float = 5.0
    tilt_deg: float = 0.0
    attitude_jitter_deg: float = 0.5
    rgb_camera: dict = field(
        default_factory=lambda: dict(
            width=1000,
            height=750,
            fx=760.0,
            fy=760.0,
            cx=501.3,
            cy=376.2,
            k1=-0.09,
            k2=0.05,
            p1=0.0008,
            p2=-0.0005,
            k3=-0.01,
        )
    )
    thermal_camera: dict = field(
        default_factory=lambda: dict(
            width=640,
            height=512,
            fx=720.0,
            fy=720.0,
            cx=322.4,
            cy=254.1,
            k1=-0.24,
            k2=0.14,
            p1=0.001,
            p2=0.0012,
            k3=-0.04,
        )
    )
    rgb_pose_noise_m: float = 0.03
    rgb_pose_noise_deg: float = 0.1
    # gnss: rtk records poses with the noise above only (an RTK drone); consumer adds what a drone
    # without RTK records (consumer_gnss_error): a position bias drifting over each flight, per-frame
    # jitter and a heading error, and the survey states no RTK (survey.yaml pose_accuracy).
    gnss: str = "rtk"
    gnss_bias_m: float = 1.5  # consumer: typical size of the drifting bias (per axis std, z half)
    gnss_drift_s: float = 60.0  # consumer: the bias and heading error change over this time
    gnss_jitter_m: float = 0.3  # consumer: per-frame position noise (std per axis)
    heading_error_deg: float = 1.5  # consumer: drifting heading error (std), a third of it per frame
    thermal_time_offset_s: float = 0.3
    thermal_lever_arm_m: list = field(default_factory=lambda: [0.05, -0.02, 0.01])
    thermal_boresight_deg: list = field(default_factory=lambda: [0.4, -0.3, 0.6])
    thermal_pose_noise_m: float = 0.05
    thermal_pose_noise_deg: float = 0.2
    jpeg_quality: int = 95
    origin_wgs84: list = field(default_factory=lambda: [48.2620, 11.6670, 480.0])
    # A scene of format dji: the camera model whose EXIF it is written with (segfly.inputs.dji.cameras; the model's
    # table entry gives its focal lengths) and whether its photos hold DJI's DewarpData (calibrated lens).
    dji_model: str = "M3T"
    dji_dewarp: bool = True

    @classmethod
    def from_dict(cls, values: dict) -> SynthConfig:
        """The settings in ``values`` (the rest at their defaults); a ConfigError names every bad one, and a
        flight plan too large to hold, before anything is planned."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known, key=str)
        if unknown:
            raise ConfigError(f"unknown synthetic survey settings: {unknown}; known: {', '.join(sorted(known))}")
        hints = typing.get_type_hints(cls)
        problems = [f"{k}: {p}" for k, v in values.items() if (p := _value_problem(k, v, hints[k]))]
        if problems:
            raise ConfigError("synthetic survey settings: " + "; ".join(problems))
        cfg = cls(**values)
        frames = cfg.frame_count()
        if frames > MAX_FRAMES:
            raise ConfigError(
                f"synthetic survey settings: the flight plan has {frames:,} frames (size_m {cfg.size_m:g}, "
                f"altitudes_m {cfg.altitudes_m}), more than the {MAX_FRAMES:,} segfly generates: "
                "shrink size_m or fly higher"
            )
        return cfg

    def pose_accuracy(self) -> dict:
        """What the survey states about its recorded poses (survey.yaml ``pose_accuracy``). The thermal frames'
        are the RGB trigger's: the late trigger and the lever arm put them that much further off."""
        if self.gnss == "rtk":
            stated = {"source": "rtk", "position_m": self.rgb_pose_noise_m, "attitude_deg": self.rgb_pose_noise_deg}
        else:
            position = float(np.hypot(self.gnss_bias_m, self.gnss_jitter_m))
            stated = {"source": "gnss", "position_m": round(position, 3), "attitude_deg": self.heading_error_deg}
        if self.thermal:
            late = self.speed_mps * abs(self.thermal_time_offset_s) + float(np.linalg.norm(self.thermal_lever_arm_m))
            stated["thermal"] = {"position_m": round(stated["position_m"] + late + self.thermal_pose_noise_m, 2)}
        return stated

    def ground_margin(self) -> float:
        """Metres of ground needed beyond the flown area so that no ray misses the terrain."""
        if self.margin_m is not None:
            return float(self.margin_m)
        reach = 0.0
        for cam in self.cameras().values():
            corner = cam.pixels_to_normalized(np.array([[-0.5, -0.5]]))[0]
            half_angle = np.arctan(np.hypot(*corner))
            reach = max(reach, np.tan(half_angle + np.radians(self.tilt_deg + 3 * self.attitude_jitter_deg)))
        return float(np.ceil(1.1 * max(self.altitudes_m) * reach + 5.0))

    def frame_count(self) -> int:
        """Frames the survey will have (RGB, and as many thermal twins), counted without planning any."""
        rgb = self.cameras()["rgb"]
        lines = [plan_size(self.size_m, a, rgb, self.forward_overlap, self.side_overlap) for a in self.altitudes_m]
        return sum(n_lines * n_frames for n_lines, n_frames in lines) * (2 if self.thermal else 1)

    def cameras(self) -> dict[str, Camera]:
        cams = {"rgb": Camera.from_dict(self.rgb_camera, "rgb")}
        if self.thermal:
            cams["thermal"] = Camera.from_dict(self.thermal_camera, "thermal")
        return cams
