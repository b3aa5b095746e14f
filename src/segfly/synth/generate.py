"""Write a synthetic survey in the survey input format (survey.py), plus its held-out ``truth/``.

What a real survey hands over goes to the survey root: images, *recorded* poses (GNSS/IMU noise;
for thermal also the unmodelled time offset, lever arm and boresight of an unsynchronised
camera), calibration. The truth goes to ``truth/``: true poses, class-id labels and depth of every
frame, and the world geometry. No pipeline stage reads ``truth/`` except oracle geometry and
evaluation.

The survey is built in ``.<name>.partial`` beside the target and renamed into place when complete;
an interrupted run resumes there, skipping frames already written. An existing target is replaced only when it
is this generator's own earlier output (its ``survey.yaml`` says so and it holds nothing else), or with ``force``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import multiprocessing as mp
import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from segfly import __version__
from segfly.base.camera import Camera, Pose, axis_angle_to_matrix
from segfly.base.io import replace_folder, write_csv, write_image, write_label, write_yaml
from segfly.base.progress import Progress
from segfly.base.taxonomy import Taxonomy
from segfly.inputs.survey import FORMAT, poses_table, write_cameras
from segfly.synth.config import SynthConfig
from segfly.synth.flight import consumer_gnss_error, lawnmower, nadir_rotation, perturb, speed_vector
from segfly.synth.render import Renderer
from segfly.synth.truth import DEPTH_UNIT_M, depth_path, encode_depth, label_path
from segfly.synth.world import generate_world

log = logging.getLogger(__name__)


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
        "source": {"generator": GENERATOR, "version": __version__, "config": dataclasses.asdict(cfg)},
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


GENERATOR = "segfly.synth"  # survey.yaml source.generator of what this module writes
STAMP = ".settings.json"  # the settings a build folder was started with
WRITTEN = {"images", "truth", "poses.csv", "cameras.yaml", "survey.yaml", STAMP, ".snakemake_timestamp"}


class OutputFolderError(ValueError):
    """An output folder that holds what replacing it would lose."""


def _foreign(folder: Path) -> list[str]:
    """What in an existing ``folder`` this generator did not write (all of it unless its survey.yaml is ours)."""
    entries = sorted(p.name for p in folder.iterdir())
    try:
        source = (yaml.safe_load((folder / "survey.yaml").read_text()) or {}).get("source") or {}
    except (OSError, yaml.YAMLError, AttributeError):
        source = {}
    ours = isinstance(source, dict) and source.get("generator") == GENERATOR
    return [e for e in entries if not ours or e not in WRITTEN]


def check_output_folder(out_dir: Path, force: bool = False) -> None:
    """Refuse to replace a file, or a folder holding anything but this generator's earlier output, unless
    ``force``."""
    if not (out_dir.exists() or out_dir.is_symlink()):
        return
    foreign = ["(a file, not a folder)"] if not out_dir.is_dir() else _foreign(out_dir)
    if foreign and not force:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        raise OutputFolderError(
            f"{out_dir}: already holds what segfly synth did not write ({shown}): refusing to replace it "
            "(choose another output folder, or pass --force to replace it and everything in it)"
        )
    if foreign:
        log.warning("%s: replacing it and what it holds (--force)", out_dir)


def _staging_dir(out_dir: Path, cfg: SynthConfig, scene: str, force: bool) -> Path:
    """The resumable build folder; cleared when it was started with other settings."""
    staging = out_dir.parent / f".{out_dir.name}.partial"
    stamp = json.dumps({"scene": scene, "config": dataclasses.asdict(cfg), "version": __version__}, sort_keys=True)
    stamp_file = staging / STAMP
    if staging.is_dir() and any(staging.iterdir()) and not stamp_file.exists() and not force:
        raise OutputFolderError(f"{staging}: is not a build folder of segfly synth: refusing to clear it (--force)")
    if staging.exists() and (not stamp_file.exists() or stamp_file.read_text() != stamp):
        log.info("discarding %s: it was started with other settings", staging)
        shutil.rmtree(staging)
    staging.mkdir(parents=True, exist_ok=True)
    stamp_file.write_text(stamp)
    return staging


def generate_survey(
    out_dir: str | Path, scene: str, cfg: SynthConfig, taxonomy: Taxonomy, workers: int = 1, force: bool = False
) -> Path:
    """Write the survey into ``out_dir`` (module docstring); ``force`` replaces a folder that is not ours."""
    out_dir = Path(out_dir)
    check_output_folder(out_dir, force)
    staging = _staging_dir(out_dir, cfg, scene, force)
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
    replace_folder(staging, out_dir)
    (out_dir / STAMP).unlink()  # after the swap: a build folder always holds its stamp
    log.info("wrote %s (%d frames)", out_dir, len(tasks))
    return out_dir
