"""The settings of a synthetic survey (config.yaml ``synthetic``), apart from the renderer: the Snakefile reads
them at every start, and a settings object must not cost the renderer's imports (open3d)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..camera import Camera
from .flight import lawnmower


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

    @classmethod
    def from_dict(cls, values: dict) -> SynthConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown synthetic survey settings: {unknown}")
        cfg = cls(**values)
        if cfg.gnss not in ("rtk", "consumer"):
            raise ValueError(f"synthetic survey setting gnss: {cfg.gnss!r} is not rtk or consumer")
        return cfg

    def pose_accuracy(self) -> dict:
        """What the survey states about its recorded poses (survey.yaml ``pose_accuracy``)."""
        if self.gnss == "rtk":
            return {"source": "rtk", "position_m": self.rgb_pose_noise_m, "attitude_deg": self.rgb_pose_noise_deg}
        position = float(np.hypot(self.gnss_bias_m, self.gnss_jitter_m))
        return {"source": "gnss", "position_m": round(position, 3), "attitude_deg": self.heading_error_deg}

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
        """Frames the survey will have (RGB, and as many thermal twins), without rendering any."""
        rgb = self.cameras()["rgb"]
        n = sum(
            len(lawnmower(self.size_m, a, rgb, self.forward_overlap, self.side_overlap, self.speed_mps))
            for a in self.altitudes_m
        )
        return n * (2 if self.thermal else 1)

    def cameras(self) -> dict[str, Camera]:
        cams = {"rgb": Camera.from_dict(self.rgb_camera, "rgb")}
        if self.thermal:
            cams["thermal"] = Camera.from_dict(self.thermal_camera, "thermal")
        return cams
