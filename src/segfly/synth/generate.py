"""Write a synthetic survey in the survey input format (survey.py), plus its held-out ``truth/``.

What a real survey hands over goes to the survey root: images, *recorded* poses (GNSS/IMU noise;
for thermal also the unmodelled time offset, lever arm and boresight of an unsynchronised
camera), calibration. The truth goes to ``truth/``: true poses, class-id labels and depth of every
frame, and the world geometry. No pipeline stage reads ``truth/`` except oracle geometry and
evaluation.

The survey is built in ``.<name>.partial`` beside the target and renamed into place when complete;
an interrupted run resumes there, skipping frames already written.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import multiprocessing as mp
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from .. import __version__
from ..camera import Camera, Pose, axis_angle_to_matrix
from ..io import write_csv, write_image, write_label, write_yaml
from ..progress import Progress
from ..survey import FORMAT, poses_table, write_cameras
from ..taxonomy import Taxonomy
from .flight import consumer_gnss_error, lawnmower, nadir_rotation, perturb, speed_vector
from .render import Renderer
from .truth import DEPTH_UNIT_M, depth_path, encode_depth, label_path
from .world import generate_world

log = logging.getLogger(__name__)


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


@dataclass(frozen=True)
class FrameTask:
    frame_id: str
    modality: str
    altitude: int
    camera: Camera
    pose: Pose  # true pose
    noise_seed: tuple


def frame_id(modality: str, altitude: int, index: int) -> str:
    return f"{modality}_{altitude}m_{index:04d}"


def image_relpath(modality: str, altitude: int, fid: str) -> str:
    return f"images/{modality}/{altitude}m/{fid}.{'jpg' if modality == 'rgb' else 'png'}"


# --------------------------------------------------------------------------- flight -> poses
def _row(frame: str, modality: str, altitude: int, pose: Pose, time_s: float, pair: str | None) -> dict:
    row = dict(
        frame_id=frame,
        modality=modality,
        altitude_m=int(altitude),
        image=image_relpath(modality, altitude, frame),
        camera_id=modality,
        timestamp_s=round(time_s, 4),
        pose=pose,
    )
    return row if pair is None else {**row, "pair_id": pair}


def plan_frames(cfg: SynthConfig, world_height) -> tuple[list[FrameTask], list[dict], list[dict]]:
    """Render tasks (true poses) and the recorded and true poses.csv rows of every frame."""
    cams = cfg.cameras()
    lever = np.asarray(cfg.thermal_lever_arm_m, float)
    boresight = axis_angle_to_matrix(np.radians(cfg.thermal_boresight_deg))
    dt = cfg.thermal_time_offset_s
    ground_z = float(world_height(np.array([cfg.size_m / 2]), np.array([cfg.size_m / 2]))[0])
    tasks, recorded, true = [], [], []
    for alt in (int(a) for a in cfg.altitudes_m):
        rng = np.random.default_rng([cfg.seed, 7, alt])
        flight = lawnmower(cfg.size_m, alt, cams["rgb"], cfg.forward_overlap, cfg.side_overlap, cfg.speed_mps, ground_z)
        errors = (
            consumer_gnss_error(
                flight,
                np.random.default_rng([cfg.seed, 11, alt]),
                cfg.gnss_bias_m,
                cfg.gnss_drift_s,
                cfg.gnss_jitter_m,
                cfg.heading_error_deg,
            )
            if cfg.gnss == "consumer"
            else None
        )
        for k, wp in enumerate(flight):
            jitter = axis_angle_to_matrix(rng.normal(0, np.radians(cfg.attitude_jitter_deg), 3))
            rgb_true = Pose.from_center(jitter @ nadir_rotation(wp.heading, cfg.tilt_deg), wp.position)
            rgb_recorded = perturb(rgb_true, rng, cfg.rgb_pose_noise_m, cfg.rgb_pose_noise_deg)
            if errors is not None:
                offset, heading = errors[0][k], axis_angle_to_matrix([0.0, 0.0, errors[1][k]])
                rgb_recorded = Pose.from_center(rgb_recorded.R @ heading.T, rgb_recorded.center + offset)
            rgb_id, th_id = frame_id("rgb", alt, wp.index), frame_id("thermal", alt, wp.index)
            twin = th_id if cfg.thermal else None
            recorded.append(_row(rgb_id, "rgb", alt, rgb_recorded, wp.time_s, twin))
            true.append(_row(rgb_id, "rgb", alt, rgb_true, wp.time_s, twin))
            tasks.append(FrameTask(rgb_id, "rgb", alt, cams["rgb"], rgb_true, (cfg.seed, 1, alt, wp.index)))
            if not cfg.thermal:
                continue
            # The thermal camera fires dt later, sits lever_arm away and is rotated by the boresight;
            # its recorded pose knows none of this (the GNSS/IMU sample at the RGB trigger, plus noise).
            centre = wp.position + speed_vector(wp, cfg.speed_mps) * dt + rgb_true.R.T @ lever
            th_true = Pose.from_center(boresight @ rgb_true.R, centre)
            th_recorded = perturb(rgb_recorded, rng, cfg.thermal_pose_noise_m, cfg.thermal_pose_noise_deg)
            recorded.append(_row(th_id, "thermal", alt, th_recorded, wp.time_s, rgb_id))
            true.append(_row(th_id, "thermal", alt, th_true, wp.time_s + dt, rgb_id))
            tasks.append(FrameTask(th_id, "thermal", alt, cams["thermal"], th_true, (cfg.seed, 2, alt, wp.index)))
    return tasks, recorded, true


# --------------------------------------------------------------------------- rendering workers
_WORKER: dict = {}


def _init_worker(world, taxonomy, root: str, jpeg_quality: int):
    _WORKER.update(renderer=Renderer(world, taxonomy, threads=1), root=Path(root), jpeg_quality=jpeg_quality)


def _outputs(root: Path, task: FrameTask) -> list[Path]:
    return [
        root / image_relpath(task.modality, task.altitude, task.frame_id),
        label_path(root, task.frame_id),
        depth_path(root, task.frame_id),
    ]


def _render_task(task: FrameTask) -> str:
    renderer, root = _WORKER["renderer"], _WORKER["root"]
    image_path, label_file, depth_file = _outputs(root, task)
    hits = renderer.cast(task.camera, task.pose)
    rng = np.random.default_rng(task.noise_seed)
    if task.modality == "rgb":
        write_image(image_path, renderer.rgb(hits, rng), [cv2.IMWRITE_JPEG_QUALITY, _WORKER["jpeg_quality"]])
    else:
        write_image(image_path, renderer.thermal(hits, rng))
    write_label(label_file, hits.labels)
    write_image(depth_file, encode_depth(hits.depth))
    return task.frame_id


# --------------------------------------------------------------------------- entry point
def _metadata(scene: str, cfg: SynthConfig, world) -> dict:
    lat, lon, h = cfg.origin_wgs84
    return {
        "format": FORMAT,
        "scene": scene,
        "modalities": ["rgb", "thermal"] if cfg.thermal else ["rgb"],
        "altitudes_m": [int(a) for a in cfg.altitudes_m],
        "pose_accuracy": cfg.pose_accuracy(),
        "world_frame": {
            "type": "local_enu",
            "axes": "x east, y north, z up; metres",
            "origin_wgs84": {"lat": lat, "lon": lon, "height_m": h},
        },
        "source": {"generator": "segfly.synth", "version": __version__, "config": dataclasses.asdict(cfg)},
        "truth": {
            "poses": "truth/poses.csv",
            "labels": "truth/labels/<frame_id>.png",
            "depth": "truth/depth/<frame_id>.png",
            "depth_unit_m": DEPTH_UNIT_M,
            "depth_encoding": "uint16 PNG of camera-frame z in depth_unit_m steps; 0 = no surface",
            "world": "truth/world.npz",
            "object_counts": world.counts,
        },
    }


def _staging_dir(out_dir: Path, cfg: SynthConfig, scene: str) -> Path:
    """The resumable build folder; cleared when it was started with other settings."""
    staging = out_dir.parent / f".{out_dir.name}.partial"
    stamp = json.dumps({"scene": scene, "config": dataclasses.asdict(cfg), "version": __version__}, sort_keys=True)
    stamp_file = staging / ".settings.json"
    if staging.exists() and (not stamp_file.exists() or stamp_file.read_text() != stamp):
        log.info("discarding %s: it was started with other settings", staging)
        shutil.rmtree(staging)
    staging.mkdir(parents=True, exist_ok=True)
    stamp_file.write_text(stamp)
    return staging


def generate_survey(out_dir: str | Path, scene: str, cfg: SynthConfig, taxonomy: Taxonomy, workers: int = 1) -> Path:
    out_dir = Path(out_dir)
    staging = _staging_dir(out_dir, cfg, scene)
    log.info(
        "synthetic scene %s: seed %d, %.0f m, altitudes %s, thermal %s",
        scene,
        cfg.seed,
        cfg.size_m,
        cfg.altitudes_m,
        cfg.thermal,
    )
    world = generate_world(cfg.seed, taxonomy, cfg.size_m, cfg.ground_margin())
    log.info(
        "world: %d terrain + %d object triangles; objects %s",
        len(world.terrain_triangles),
        len(world.object_triangles),
        world.counts,
    )
    tasks, recorded, true = plan_frames(cfg, world.terrain_height)
    todo = [t for t in tasks if not all(p.exists() for p in _outputs(staging, t))]
    log.info("%d frames planned, %d to render (%d already done)", len(tasks), len(todo), len(tasks) - len(todo))

    progress = Progress(f"render {scene}", len(todo), log)
    args = (world, taxonomy, str(staging), cfg.jpeg_quality)
    if workers > 1 and len(todo) > 1:
        # fork: the workers inherit the world instead of regenerating or unpickling it.
        with mp.get_context("fork").Pool(workers, _init_worker, args) as pool:
            for _ in pool.imap_unordered(_render_task, todo, chunksize=2):
                progress.step()
    else:
        _init_worker(*args)
        for task in todo:
            _render_task(task)
            progress.step()

    write_csv(staging / "poses.csv", poses_table(recorded))
    write_csv(staging / "truth" / "poses.csv", poses_table(true))
    write_cameras(staging / "cameras.yaml", cfg.cameras())
    world.save(staging / "truth" / "world.npz")
    write_yaml(staging / "survey.yaml", _metadata(scene, cfg, world))
    (staging / ".settings.json").unlink()
    if out_dir.exists():
        shutil.rmtree(out_dir)
    os.replace(staging, out_dir)
    log.info("wrote %s (%d frames)", out_dir, len(tasks))
    return out_dir
