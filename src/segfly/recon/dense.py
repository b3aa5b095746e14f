"""The dense stage: a fused point cloud with per-point visibility from the sparse model.

``cpu`` is our multi-view stereo (:mod:`segfly.recon.mvs_cpu`); ``colmap`` runs COLMAP's
patch-match stereo and fusion, which need pycolmap built with CUDA.
"""

from __future__ import annotations

import logging
import struct
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pycolmap

from segfly.base.io import write_table
from segfly.geometry.cloud import read_ply, voxel_mean, write_ply
from segfly.inputs.survey import load_cameras
from segfly.recon import mvs_cpu
from segfly.recon.gates import GateSettings, cloud_coverage
from segfly.recon.healing import dense_remedy
from segfly.recon.sfm import ReconstructionError, SparseModel, image_names

log = logging.getLogger(__name__)

METHODS = ("cpu", "colmap")


def load_sparse(frames: pd.DataFrame, sparse_dir: str | Path, modality: str):
    """(frames of the modality that registered, camera, refined poses, sparse model) of a sparse stage."""
    sparse_dir = Path(sparse_dir)
    frames = frames[frames.modality == modality].reset_index(drop=True)
    root, names = image_names(frames)
    model = SparseModel.read(sparse_dir / "model", dict(zip(names, frames.frame_id)))
    camera = load_cameras(sparse_dir / "cameras.yaml")[frames.camera_id.iloc[0]]
    poses = model.poses()
    return frames[frames.frame_id.isin(poses)].reset_index(drop=True), camera, poses, model


def cpu_mvs(frames, camera, poses, model, work_dir: Path, settings: mvs_cpu.MvsSettings, threads: int):
    """Depth maps of the reference views (settings.reference_overlap), each matched with its stereo partners among
    all views, checked against the other reference views' and fused."""
    ids = list(frames.frame_id)
    xyz, seen = model.points()
    centres = dict(zip(ids, (poses[f].center for f in ids)))

    def neighbours_among(views):
        return mvs_cpu.choose_neighbours(
            views,
            np.array([centres[f] for f in views]),
            xyz,
            seen,
            settings.consistency_neighbours,
            settings.min_angle_deg,
        )

    heights = mvs_cpu.view_heights(ids, poses, camera, xyz, seen)
    references = mvs_cpu.reference_views(ids, poses, camera, heights, settings.reference_overlap)
    partners = neighbours_among(ids)
    lonely = [f for f in references if not partners[f]]
    if lonely:
        log.warning("%d frames share too few points with any other frame for stereo: %s", len(lonely), lonely[:10])
    log.info(
        "depth maps of %d of %d views (reference_overlap %.2f)", len(references), len(ids), settings.reference_overlap
    )
    cache = mvs_cpu.DepthCache(work_dir / "depth", camera, settings)
    paths = mvs_cpu.compute_depth_maps(
        references,
        dict(zip(frames.frame_id, frames.image_path)),
        camera,
        poses,
        xyz,
        seen,
        partners,
        cache,
        settings,
        threads,
    )
    checks = partners if len(references) == len(ids) else neighbours_among(references)
    return mvs_cpu.fuse(references, camera, poses, paths, checks, settings, work_dir / "fusion", threads)


def colmap_mvs(frames, sparse_dir: Path, work_dir: Path, voxel_m: float, min_views: int):
    """COLMAP's undistortion, patch-match stereo and fusion (CUDA only), voxelised like the cpu path."""
    if not pycolmap.has_cuda:
        raise ReconstructionError(
            "reconstruction.dense: colmap needs pycolmap built with CUDA, and this pycolmap has none "
            "(pycolmap.has_cuda is False); use reconstruction.dense: cpu here"
        )
    root, _ = image_names(frames)
    mvs_dir = work_dir / "colmap_mvs"
    pycolmap.undistort_images(mvs_dir, sparse_dir / "model", root)
    pycolmap.patch_match_stereo(mvs_dir)
    fused = mvs_dir / "fused.ply"
    pycolmap.stereo_fusion(fused, mvs_dir)
    xyz = read_ply(fused)["xyz"]
    # fused.ply.vis: uint64 count, then per point uint32 n and n uint32 image indices, in the order of
    # the undistorted model's registered images.
    undistorted = pycolmap.Reconstruction(str(mvs_dir / "sparse"))
    order = [undistorted.images[i].name for i in sorted(undistorted.reg_image_ids())]
    name_to_frame = dict(zip(image_names(frames)[1], frames.frame_id))
    frame_ids = np.array([name_to_frame[n] for n in order])
    data = (mvs_dir / "fused.ply.vis").read_bytes()
    (count,), pos, samples, owners = struct.unpack_from("<Q", data, 0), 8, [], []
    for k in range(count):
        (n,) = struct.unpack_from("<I", data, pos)
        idx = np.frombuffer(data, "<u4", n, pos + 4)
        samples.append(np.full(n, k))
        owners.append(idx)
        pos += 4 + 4 * n
    samples, owners = np.concatenate(samples), np.concatenate(owners).astype(np.int32)
    points, visibility, _ = voxel_mean(xyz[samples], owners, voxel_m, frame_ids, min_views)
    return points, visibility


def _attempt(frames, camera, poses, model, sparse_dir, work_dir, method, settings, threads, what, cell_m):
    """One dense run: (points, visibility) and its report row (coverage of the flown area in
    ``cell_m`` cells)."""
    start = time.perf_counter()
    if method == "cpu":
        xyz, visibility = cpu_mvs(frames, camera, poses, model, work_dir, settings, threads)
    else:
        xyz, visibility = colmap_mvs(frames, Path(sparse_dir), work_dir, settings.voxel_m, settings.min_views)
    centres = np.array([poses[f].center for f in frames.frame_id])
    row = {
        "attempt": what,
        "frames": len(frames),
        "points": len(xyz),
        "median_views": float(np.median(np.diff(visibility.indptr))) if len(xyz) else 0.0,
        "cloud_coverage": round(cloud_coverage(xyz, centres, cell_m), 4) if len(xyz) else 0.0,
        "seconds": round(time.perf_counter() - start, 1),
    }
    return (xyz, visibility), row


def write_dense(
    frames: pd.DataFrame,
    sparse_dir: str | Path,
    modality: str,
    out_dir: str | Path,
    work_dir: str | Path,
    method: str,
    settings: mvs_cpu.MvsSettings,
    threads: int = 2,
    gates: GateSettings | None = None,
) -> dict:
    """``points.ply`` (xyz), ``visibility.npz`` and ``report`` (.parquet/.md, a row per attempt) of one
    modality. ``gates``: a cloud covering less than they ask is made once more with what segfly can change
    (segfly.recon.healing: full-size stereo, more partners), and the better one kept; None: no retry."""
    if method not in METHODS:
        raise ReconstructionError(f"reconstruction.dense: {method!r} is not one of {METHODS}")
    out_dir, work_dir = Path(out_dir), Path(work_dir)
    frames, camera, poses, model = load_sparse(frames, sparse_dir, modality)
    cell_m = (gates or GateSettings()).coverage_cell_m
    run = lambda tried, what: _attempt(  # noqa: E731
        frames, camera, poses, model, sparse_dir, work_dir, method, tried, threads, what, cell_m
    )
    best, first = run(settings, "as configured")
    attempts = [first]
    if gates and method == "cpu" and first["cloud_coverage"] < gates.min_cloud_coverage:
        healed, said = dense_remedy(settings)
        log.warning(
            "%s: the dense cloud covers %.0f%% of the flown area (gate %.0f%%); once more with %s",
            modality,
            100 * first["cloud_coverage"],
            100 * gates.min_cloud_coverage,
            said,
        )
        cloud, second = run(healed, said)
        attempts.append(second)
        if second["cloud_coverage"] > first["cloud_coverage"]:
            best = cloud
    xyz, visibility = best
    if len(xyz) == 0:
        raise ReconstructionError(f"{modality}: the dense reconstruction is empty (no depth agreed across views)")
    write_ply(out_dir / "points.ply", xyz)
    visibility.save(out_dir / "visibility.npz")
    report = pd.DataFrame(attempts).assign(modality=modality, method=method)
    write_table(out_dir / "report", report[["modality", "method", *attempts[0]]])
    return attempts[-1]
