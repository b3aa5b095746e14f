"""Benchmarks of the hot paths; prints figures (``make bench`` or ``python -m segfly.bench.run``).

Wall-clock numbers belong here, never in unit tests.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from segfly.base.camera import Pose, project
from segfly.base.jit import njit
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.zbuffer import PREFETCH_AHEAD, _prefetch_pixel
from segfly.synth.generate import SynthConfig

REPO_TAXONOMY = Path(__file__).resolve().parents[3] / "config" / "taxonomy.yaml"
REPO_CONFIDENCE = REPO_TAXONOMY.parent / "confidence.yaml"
CAMERAS = SynthConfig(thermal=True).cameras()  # the synthetic survey's default RGB and thermal cameras
RGB, THERMAL = CAMERAS["rgb"], CAMERAS["thermal"]


def _best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def bench_projection(repeats: int) -> dict:
    rng = np.random.default_rng(0)
    pose = Pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 40.0])
    figures = {}
    for n in (100_000, 1_000_000, 4_000_000):
        points = np.c_[rng.uniform(-30, 30, (n, 2)), rng.uniform(-2, 5, n)]
        t = _best_of(lambda: project(points, pose, RGB), repeats)
        figures[f"project_{n}_points"] = {
            "ms": round(t * 1e3, 2),
            "mpoints_per_s": round(n / t / 1e6, 1),
            "gb_per_s_in_out": round(n * 24 * 2 / t / 1e9, 2),
        }
    grid = RGB.pixel_grid().reshape(-1, 2)
    t = _best_of(lambda: RGB.pixels_to_normalized(grid), repeats)
    figures["undistort"] = {
        "pixels": len(grid),
        "ms": round(t * 1e3, 2),
        "mpixels_per_s": round(len(grid) / t / 1e6, 1),
    }
    return figures


def bench_render(repeats: int) -> dict:
    from segfly.synth.flight import nadir_rotation
    from segfly.synth.render import Renderer
    from segfly.synth.world import generate_world

    taxonomy = Taxonomy.load(REPO_TAXONOMY)
    start = time.perf_counter()
    world = generate_world(1, taxonomy)
    figures = {"world_generation_s": round(time.perf_counter() - start, 2), "world": "150 m, seed 1"}
    renderer = Renderer(world, taxonomy, threads=1)
    pose = Pose.from_center(nadir_rotation(0.0, 10.0), [75.0, 75.0, 40.0])
    rng = np.random.default_rng(0)
    for name, cam, shade in (("rgb", RGB, renderer.rgb), ("thermal", THERMAL, renderer.thermal)):
        renderer.cast(cam, pose)  # ray directions cached, numba compiled
        t = _best_of(lambda: shade(renderer.cast(cam, pose), rng), repeats)
        figures[name] = {  # one thread, the sun map's shadows included
            "size": f"{cam.width}x{cam.height}",
            "ms": round(t * 1e3, 1),
            "mrays_per_s": round(cam.width * cam.height / t / 1e6, 2),
        }
    return figures


def _one_thread() -> None:
    """Numba, OpenCV and open3d on one thread each, so both sides of a comparison use one core. open3d's
    ``project_to_depth_image`` runs on TBB, which OMP_NUM_THREADS does not reach: on 2 cores it took 1.47 s of
    CPU in 0.74 s until ``set_max_threads(1)`` (then 0.56 s of both)."""
    import os

    os.environ["OMP_NUM_THREADS"] = "1"  # open3d's OpenMP parts read it when they start: before its first import
    import warnings

    import cv2
    import numba
    import open3d as o3d

    with warnings.catch_warnings():  # starting numba's pool may warn of an old TBB, which it then does not use
        warnings.simplefilter("ignore")
        numba.set_num_threads(1)
    cv2.setNumThreads(1)
    o3d.utility.set_max_threads(1)


def _cpu_and_wall(fn, repeats: int) -> tuple[float, float]:
    """Least wall-clock and least process CPU time over ``repeats`` runs (CPU time ~ wall: one thread ran)."""
    return _interleaved([fn], repeats)[0]


def _interleaved(fns, repeats: int) -> list[tuple[float, float]]:
    """:func:`_cpu_and_wall` of each of ``fns``, run in turn ``repeats`` times: a ratio of two of them then
    compares runs made under the same load."""
    best = [[float("inf"), float("inf")] for _ in fns]
    for _ in range(repeats):
        for fn, figure in zip(fns, best):
            w, c = time.perf_counter(), time.process_time()
            fn()
            figure[0], figure[1] = min(figure[0], time.perf_counter() - w), min(figure[1], time.process_time() - c)
    return [tuple(figure) for figure in best]


def semantic_scene(n_points: int, width: int, height: int, order: str, seed: int = 0):
    """The render bench's view (40 m nadir over 6 m blocks of ground classes and roofs, all ``n_points`` in
    view, OpenCV distortion) and its points in ``order``: "random", or "coherent" (sorted along 0.5 m cells,
    as a voxel-fused cloud comes)."""
    from segfly.base.camera import Camera

    rng = np.random.default_rng(seed)
    camera = Camera(
        width, height, 0.76 * width, 0.76 * width, (width - 1) / 2, (height - 1) / 2, (-0.09, 0.05, 8e-4, -5e-4, -0.01)
    )
    pose = Pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 40.0])  # 40 m above the ground, looking down
    half_x, half_y = 0.5 * 40 * width / camera.fx, 0.5 * 40 * height / camera.fy
    xy = rng.uniform([-half_x, -half_y], [half_x, half_y], (n_points, 2))
    if order == "coherent":
        cells = np.floor((xy + [half_x, half_y]) / 0.5).astype(np.int64)
        xy = xy[np.argsort(cells[:, 0] * (cells[:, 1].max() + 1) + cells[:, 1], kind="stable")]
    blocks = (np.floor(xy[:, 0] / 6) + 7 * np.floor(xy[:, 1] / 6)).astype(np.int64)
    roofs = (blocks % 5) == 0
    points = np.c_[xy, np.where(roofs, 6.0, 0.0)].astype(np.float32)  # as a PLY cloud holds them
    labels = np.where(roofs, 17, np.array([1, 6, 3, 4, 13])[blocks % 5]).astype(np.uint8)
    return points, labels, pose, camera


def _maps_alone(points, point_labels, ranges, pose, camera):
    """What :func:`label_zbuffer` reads in ``ranges``, projected beforehand: each point's pixel (int32, -1 outside or
    behind, by the fused kernel's pixel test), depth and label, in the order it reads them (13 bytes a point, as the
    fused kernel reads); and the timed part, the z-buffer's map writes alone into fresh maps: what projection + z-buffer
    would cost with a free projection. The depth stays float64: the fused kernel compares it so with the float32
    map, and float32 ties would keep other points."""
    from segfly.geometry.zbuffer import _pixels_of_chunk, frame_maps

    read = np.concatenate([np.arange(a, b) for a, b in ranges])
    uv, depth = project(points[read], pose, camera)
    pixels = np.empty(len(read), np.int64)  # the fused kernel's own pixel test, over all of them at once
    _pixels_of_chunk(np.vstack([uv.T, depth]), len(read), camera.width, camera.height, pixels)
    pixels, labels = pixels.astype(np.int32), np.ascontiguousarray(point_labels[read])

    def write():
        maps = frame_maps(camera.height, camera.width)[:2]
        return _write_maps(pixels, depth, labels, *maps)

    write()  # compiled before it is timed
    return write


@njit(cache=True)
def _write_maps(pixels, depth, point_labels, labels, zmap):
    """The fused z-buffer's scatter (segfly.geometry.zbuffer._label_zbuffer) over pixels given, its prefetch too."""
    flat_l, flat_z, no_index = labels.ravel(), zmap.ravel(), np.empty(0, np.int32)
    for q in range(pixels.shape[0]):
        ahead = q + PREFETCH_AHEAD
        if ahead < pixels.shape[0]:
            _prefetch_pixel(pixels[ahead], point_labels[ahead], flat_z, flat_l, no_index, False)
        p, c = pixels[q], point_labels[q]
        if p >= 0 and c != 0 and depth[q] < flat_z[p]:
            flat_z[p] = depth[q]
            flat_l[p] = c
    return labels, zmap


def bench_semantic_render(n_points: int = 5_000_000, width: int = 4000, height: int = 3000, repeats: int = 3) -> dict:
    """The four-stage renderer on one frame with ``n_points`` in view, beside open3d's (pinhole) depth
    projection of the same float32 points, one thread each, for the points in random and coherent order;
    stage 1's map writes alone (the points projected beforehand: how near the memory's cost stage 1 runs, and
    what no faster projection removes); and the renderer with the confidence map as the render rule makes it
    (segfly.render.confidence.model)."""
    _one_thread()
    import open3d as o3d

    from segfly.geometry.tiles import PointTiles
    from segfly.geometry.zbuffer import label_zbuffer
    from segfly.render.confidence.evidence import pixel_evidence
    from segfly.render.confidence.model import confidence_map, modality_model
    from segfly.render.confidence.strata import STRATA
    from segfly.render.semantic import RenderSettings, render_labels

    figures = {
        "points": n_points,
        "width": width,
        "height": height,
        "threads": 1,
        "open3d_threads": o3d.utility.get_max_threads(),
    }
    for order in ("random", "coherent"):
        points, labels, pose, camera = semantic_scene(n_points, width, height, order)
        settings = RenderSettings.for_modality("rgb", width)
        tiles = PointTiles(points)
        ranges, ordered = tiles.candidate_ranges(pose, camera), tiles.in_tile_order(labels)
        cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(points))
        K = o3d.core.Tensor(camera.K.astype(np.float32))
        extrinsic = o3d.core.Tensor(pose.matrix().astype(np.float32))
        maps_alone = _maps_alone(tiles.sorted_points, ordered, ranges, pose, camera)
        stage1, alone, theirs = _interleaved(  # in turn: their ratios compare runs under the same load
            [
                lambda: label_zbuffer(tiles.sorted_points, ordered, pose, camera, ranges),
                maps_alone,
                lambda: cloud.project_to_depth_image(width, height, K, extrinsic, 1.0, 1000.0),
            ],
            repeats,
        )
        model = modality_model(REPO_CONFIDENCE, "rgb")
        terms, lut = tiles.in_tile_order(np.zeros(len(points), np.float32)), model.score_lut()  # values: no cost

        def with_confidence(labels=labels):  # as the render rule: the map and the self-check's strata counts
            trace = {}
            rendered, zmap = render_labels(points, labels, pose, camera, settings, tiles, trace)
            counts = np.zeros(STRATA, np.int64)
            return confidence_map(model, pixel_evidence(trace, rendered, zmap), terms, lut, counts), counts

        full, confident = _interleaved(
            [lambda: render_labels(points, labels, pose, camera, settings, tiles), with_confidence], repeats
        )
        figures[order] = {
            "points_read": int((ranges[:, 1] - ranges[:, 0]).sum()),
            **_stage_seconds(
                label_zbuffer(tiles.sorted_points, ordered, pose, camera, ranges), stage1[0], settings, repeats
            ),
            "render_four_stages_s": round(full[0], 4),
            "project_and_zbuffer_s": round(stage1[0], 4),
            "render_with_confidence_s": round(confident[0], 4),
            "open3d_project_to_depth_image_s": round(theirs[0], 4),
            "open3d_over_ours": round(theirs[0] / stage1[0], 2),
            # the z-buffer's map writes alone, each point's pixel given: the part of stage 1 no projection removes
            "zbuffer_maps_alone_s": round(alone[0], 4),
            "open3d_over_maps_alone": round(theirs[0] / alone[0], 2),
            "cpu_s": {
                "four_stages": round(full[1], 4),
                "project_and_zbuffer": round(stage1[1], 4),
                "open3d": round(theirs[1], 4),
                "with_confidence": round(confident[1], 4),
            },
            "confidence_over_render_cpu": round(confident[1] / full[1], 3),
        }
    figures["settings"] = {
        "occlusion_window": settings.occlusion_window,
        "splat_radius": settings.splat_radius,
        "final_k": settings.final_k,
    }
    return figures


def _stage_seconds(projected, project_s: float, settings, repeats: int) -> dict:
    """Least wall seconds of each stage alone on its input (``project_s``, already measured: projection with the
    z-buffer that gave ``projected``; the occlusion filter, the splat, the fill, the final kNN), and the holes
    the fill met: where the four stages' time goes."""
    from segfly.render import semantic as s

    labels, depth = projected
    stages = {"project_and_zbuffer": project_s}
    occlusion = []
    for _ in range(repeats):  # in place on the depth map: a fresh copy each time, not timed
        scratch = depth.copy()
        start = time.perf_counter()
        filtered = s._occlusion_filter(labels, scratch, settings.occlusion_window, settings.tau_m)
        occlusion.append(time.perf_counter() - start)
    stages["occlusion_filter"] = min(occlusion)
    splatted, nearest = s._splat(filtered, scratch, settings.splat_radius)
    stages["splat"] = _cpu_and_wall(lambda: s._splat(filtered, scratch, settings.splat_radius), repeats)[0]
    fill = (splatted, nearest, settings.fill_k, settings.max_fill_px)
    filled, _ = s._depth_guided_fill(*fill)
    stages["fill"] = _cpu_and_wall(lambda: s._depth_guided_fill(*fill), repeats)[0]
    stages["final_knn"] = _cpu_and_wall(lambda: s._knn_majority(filled, settings.final_k), repeats)[0]
    return {"stages_s": {k: round(v, 4) for k, v in stages.items()}, "holes_before_fill": int((splatted == 0).sum())}


def _rss_mb(field: str) -> float:
    """``VmRSS`` or ``VmHWM`` (peak) of this process in MB, from /proc (Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"/proc/self/status has no {field}")


def _reset_peak_rss() -> bool:
    """Start a new peak-RSS window (Linux: writing 5 to clear_refs resets VmHWM); False where not allowed."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def bench_fullres(rgb_points: int = 15_000_000, thermal_points: int = 2_000_000) -> dict:
    """One full-size frame per modality rendered end to end as the render rule does (render_frames: a float64
    cloud as read_ply gives, its tile index, the four stages, the label and preview PNGs, coverage), one
    thread: a job's first frame (seconds and peak memory above the loaded cloud, its temporaries allocated),
    then a later frame's seconds without and with the confidence map and strata the rule adds (the
    repository's model, lifting evidence drawn at random: its values cost nothing)."""
    import tempfile
    from functools import partial

    import pandas as pd

    from segfly.render.confidence.model import modality_model
    from segfly.render.frames import render_frames
    from segfly.render.semantic import RenderSettings

    taxonomy = Taxonomy.load(REPO_TAXONOMY)
    figures = {}
    for name, n, (width, height) in (("rgb", rgb_points, (5472, 3648)), ("thermal", thermal_points, (640, 512))):
        points, labels, pose, camera = semantic_scene(n, width, height, "coherent")
        points = points.astype(np.float64)  # the rule's cloud, as read_ply returns it
        frames = pd.DataFrame({"frame_id": [f"{name}_0000"], "camera_id": [name]})
        settings = RenderSettings.for_modality(name, width)
        model, evidence = modality_model(REPO_CONFIDENCE, name), _random_point_evidence(n)

        def render(out, k=n, confidence=None, points=points, labels=labels, evidence=evidence):
            part = {key: v[:k] for key, v in evidence.items()}
            geometry = ({frames.frame_id[0]: pose}, {name: camera})
            return render_frames(
                points[:k], labels[:k], frames, *geometry, settings, taxonomy, out, 1, confidence, part
            )

        with tempfile.TemporaryDirectory() as out:
            render(Path(out) / "warm-up", 1000, model)  # numba compiled
            loaded, peak_known = _rss_mb("VmRSS"), _reset_peak_rss()
            start = time.perf_counter()
            coverage = render(Path(out) / name)
            first = time.perf_counter() - start
            peak = round(_rss_mb("VmHWM")) if peak_known else None
            # a job's later frames find the first one's temporaries (render.semantic._scratch): those in turn, warm
            (seconds, _), (with_confidence, _) = _interleaved(
                [
                    partial(render, Path(out) / name),
                    partial(render, Path(out) / f"{name}_confidence", confidence=model),
                ],
                2,
            )
            peak_all = round(_rss_mb("VmHWM")) if peak_known else None
        figures[name] = {
            "size": f"{width}x{height}",
            "points_in_view": n,
            "first_frame_seconds": round(first, 2),
            "seconds": round(seconds, 2),
            "seconds_with_confidence": round(with_confidence, 2),
            "confidence_over_render": round(with_confidence / seconds, 3),
            "labelled_fraction": round(float(coverage.labelled_fraction[0]), 4),
            "rss_with_cloud_mb": round(loaded),
            "peak_rss_mb": peak,
            "peak_rss_with_confidence_mb": peak_all,  # the later frames' too, the confidence map's among them
        }
        del points, labels, evidence, render  # before the next modality's cloud: each peak its own
    return figures


def _random_point_evidence(n: int, seed: int = 0) -> dict:
    """Lifting's per-point evidence (confidence.evidence.point_evidence) of the right types, drawn at random."""
    rng = np.random.default_rng(seed)
    return {
        "votes": rng.integers(0, 30, n).astype(np.uint16),
        "vote_margin": rng.random(n, np.float32),
        "knn_m": rng.exponential(0.2, n).astype(np.float32),
        "agreement": rng.random(n, np.float32),
    }


def bench_warp(repeats: int = 3) -> dict:
    """RGB_aligned maps of one 640x512 thermal frame from a 1000x750 RGB twin over a 10 cm ground cloud."""
    from segfly.geometry.tiles import PointTiles
    from segfly.register.warp import Twin, apply, box_maps, depth_maps

    rng = np.random.default_rng(0)
    xy = np.mgrid[-40:40:0.1, -40:40:0.1].reshape(2, -1).T
    points = np.c_[xy, rng.normal(0, 0.05, len(xy))]
    tiles = PointTiles(points)
    twin = Twin(
        Pose.from_center(np.diag([1.0, -1.0, -1.0]), [1.5, 0.0, 40.0]),
        THERMAL,
        Pose.from_center(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 40.0]),
        RGB,
    )
    image = rng.integers(0, 255, (RGB.height, RGB.width, 3), dtype=np.uint8)
    figures = {
        "cloud_points": len(points),
        "thermal": f"{THERMAL.width}x{THERMAL.height}",
        "rgb": f"{RGB.width}x{RGB.height}",
    }
    for name, maps_of in (("box", box_maps), ("depth", depth_maps)):
        maps_of(points, twin, tiles)  # compiled
        figures[f"{name}_maps_s"] = round(_best_of(lambda: maps_of(points, twin, tiles), repeats), 4)
    maps = box_maps(points, twin, tiles)
    figures["remap_s"] = round(_best_of(lambda: apply(image, maps), repeats), 4)
    return figures


def bench_ingest(n_images: int = 1000) -> dict:
    """DJI metadata of ``n_images`` images (links to the Brighton Beach images, if present)."""
    import os
    import tempfile

    from segfly.inputs.dji.ingest import scan

    source = Path(__file__).resolve().parents[4] / "shared" / "data" / "brighton_beach" / "images"
    originals = sorted(source.glob("*.JPG"))
    if not originals:
        return {"skipped": f"no DJI images under {source}"}
    with tempfile.TemporaryDirectory() as folder:
        for k in range(n_images):
            os.symlink(originals[k % len(originals)], Path(folder) / f"IMG_{k:05d}.JPG")
        start = time.perf_counter()
        metas, skipped = scan(Path(folder))
        seconds = time.perf_counter() - start
    return {"images": n_images, "read": len(metas), "skipped": len(skipped), "seconds": round(seconds, 2)}


def bench_firefly(steps: int = 2, batch: int = 2, height: int = 448, width: int = 592) -> dict:
    """Training steps of Firefly's ViT-B/16 (random weights): the RGB head stage (encoder frozen, no
    backward through it) and a Rein stage (backward through every block); fp16 autocast on CUDA."""
    import torch

    from segfly.firefly.losses import dice_loss
    from segfly.firefly.model import Firefly
    from segfly.firefly.train import _autocast, set_trainable
    from segfly.firefly.vit import DinoV3, VitConfig

    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    model = Firefly(DinoV3(VitConfig.vitb16())).to(device)
    images = torch.randn(batch, 3, height, width, device=device)
    target = torch.randint(0, 15, (batch, height, width), device=device)
    figures = {"device": str(device), "batch": batch, "size": [height, width]}
    for stage, trainable, forward in (
        ("rgb_head", ("rgb_head",), model.rgb),
        ("rein_thermal", ("rein", "thermal_head"), model.thermal),
    ):
        optimizer = torch.optim.AdamW(set_trainable(model, trainable), lr=1e-4)
        scaler = torch.amp.GradScaler("cuda", enabled=device.type == "cuda")

        def step():
            with _autocast(device, True):
                loss = dice_loss(forward(images), target)
            optimizer.zero_grad()
            scaler.scale(loss).backward()
            scaler.step(optimizer)
            scaler.update()
            if device.type == "cuda":
                torch.cuda.synchronize()

        step()  # warm-up
        seconds = _best_of(step, steps)
        figures[f"{stage}_images_per_s"] = round(batch / seconds, 2)
    return figures


def _dry_run(project: Path) -> dict:
    import re

    from segfly.bench.scale import snakemake

    run, seconds = snakemake(project, "-n", "all")
    if run.returncode != 0:
        raise RuntimeError(f"dry run of {project} failed:\n{run.stderr[-2000:]}")
    total = re.search(r"^total\s+(\d+)", run.stdout, re.M)
    return {"seconds": round(seconds, 2), "jobs": int(total.group(1)) if total else 0}


def bench_dag(frames: int = 5000) -> dict:
    """Dry runs (a fresh project, nothing built): the default config, and one synthetic RGB-T scene whose
    world is scaled until its survey has about ``frames`` frames."""
    import shutil
    import tempfile

    import yaml

    repo = Path(__file__).resolve().parents[3]
    defaults = yaml.safe_load((repo / "config" / "config.yaml").read_text())
    size = 100.0
    while SynthConfig(**{**_synth_keys(defaults), "size_m": size, "thermal": True}).frame_count() < frames:
        size *= 1.05
    scaled = SynthConfig(**{**_synth_keys(defaults), "size_m": round(size), "thermal": True})
    figures = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, config, sheet in (
            ("default", defaults, (repo / "config" / "scenes.tsv").read_text()),
            (
                f"one_scene_{scaled.frame_count()}_frames",
                {**defaults, "synthetic": {**defaults["synthetic"], "size_m": round(size), "scenes": {}}},
                "scene\tsurvey\tsynthetic\tseed\tsplit\tseason\tenvironment\nbig\t\trgbt\t1\ttrain\tsummer\trural\n",
            ),
        ):
            project = Path(tmp) / name
            (project / "config").mkdir(parents=True)
            shutil.copy(repo / "config" / "taxonomy.yaml", project / "config")
            (project / "config" / "scenes.tsv").write_text(sheet)
            (project / "config" / "config.yaml").write_text(yaml.safe_dump(config))
            figures[name] = _dry_run(project)
    return figures


def _synth_keys(config: dict) -> dict:
    return {k: v for k, v in config["synthetic"].items() if k != "scenes"}


def main(argv=None) -> None:
    import json

    from segfly.bench.records import HISTORY, append, record

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("what", nargs="?", default="all", choices=["all", *BENCHES, "firefly", "scale"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--points", type=int, default=5_000_000, help="render: points in view")
    parser.add_argument("--width", type=int, default=4000, help="render: image width")
    parser.add_argument("--height", type=int, default=3000, help="render: image height")
    parser.add_argument(
        "--fullres-points", type=int, default=15_000_000, help="fullres: points in view of the 5472x3648 frame"
    )
    parser.add_argument("--frames", type=int, default=5000, help="dag: frames of the scaled scene")
    parser.add_argument("--scenes", type=int, default=20, help="plan: scenes of the SegFly-sized sheet")
    parser.add_argument("--scene-frames", type=int, default=1750, help="plan: frames of each of its scenes")
    parser.add_argument("--factors", type=float, nargs="+", default=[1, 4, 16], help="scale: areas, x the demo's")
    parser.add_argument("--workdir", type=Path, help="scale: where the projects are built (results/scale_bench)")
    parser.add_argument("--cores", type=int, default=2, help="scale: snakemake -j")
    parser.add_argument("--history", type=Path, default=HISTORY, help="where each run's record is appended")
    parser.add_argument("--no-record", action="store_true", help="print the figures only")
    args = parser.parse_args(argv)
    runs = {
        "camera": lambda: bench_projection(args.repeats),
        "synth": lambda: bench_render(args.repeats),
        "render": lambda: bench_semantic_render(args.points, args.width, args.height, args.repeats),
        "fullres": lambda: bench_fullres(args.fullres_points),
        "warp": lambda: bench_warp(args.repeats),
        "ingest": lambda: bench_ingest(),
        "dag": lambda: bench_dag(args.frames),
        "plan": lambda: _bench_plan(args),
        "firefly": lambda: bench_firefly(args.repeats),  # not in "all": needs the PyTorch extra
        "scale": lambda: _bench_scale(args),  # not in "all": builds scenes up to 16x the demo's (tens of minutes)
    }
    for name in BENCHES if args.what == "all" else [args.what]:
        figures = runs[name]()
        print(json.dumps({name: figures}, indent=2), flush=True)
        if not args.no_record and not isinstance(figures.get("skipped"), str):  # a bench without its data
            print(f"recorded in {append(record(name, figures), args.history)}", flush=True)


BENCHES = ("camera", "synth", "render", "fullres", "warp", "ingest", "dag", "plan")  # what `all` runs


def _bench_plan(args) -> dict:
    from segfly.bench.plan import bench_plan

    return bench_plan(args.scenes, args.scene_frames)


def _bench_scale(args) -> dict:
    from segfly.bench.scale import bench_scale

    return bench_scale(args.factors, args.workdir, args.cores)


if __name__ == "__main__":
    main()
