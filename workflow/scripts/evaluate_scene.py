from pathlib import Path

import numpy as np
import pandas as pd

from segfly.cloud import read_ply
from segfly.lift import LiftSettings, load_sources
from segfly.logs import logging_to
from segfly.manifest import frame_poses
from segfly.render.semantic import RenderSettings
from segfly.survey import load_cameras
from segfly.taxonomy import Taxonomy
from segfly.transfer_scores import SceneData, evaluate_scene, with_geometry

p, i = snakemake.params, snakemake.input
with logging_to(snakemake.log[0]):
    taxonomy = Taxonomy.load(p.taxonomy)
    frames = pd.read_parquet(i.frames)
    cameras = load_cameras(i.cameras)
    poses = frame_poses(frames, pd.read_parquet(i.poses))
    listing = pd.read_parquet(i.listing)
    cloud = read_ply(i.cloud)
    data = SceneData(Path(i.survey), frames,
                     load_sources(listing, p.labels_dir, poses, cameras, dict(zip(frames.frame_id, frames.camera_id)), taxonomy),
                     list(listing.frame_id), cloud["xyz"], cloud["label"], poses, cameras,
                     Path(p.labels_root), taxonomy,
                     {m: RenderSettings.for_modality(m, cameras[g.camera_id.iloc[0]].width, **p.render[m])
                      for m, g in frames.groupby("modality")},
                     LiftSettings(**p.lift), [taxonomy.id_of(n) for n in p.prior])
    oracle = None
    if hasattr(i, "oracle_points"):
        oracle = with_geometry(data, read_ply(i.oracle_points)["xyz"], frame_poses(frames, pd.read_parquet(i.oracle_poses)),
                               load_cameras(Path(i.survey) / "cameras.yaml"))
    evaluate_scene(data, snakemake.output[0], np.load(i.truth_labels), p.tradeoff_fractions, p.tradeoff_frames, oracle,
                   p.ablation_scales, p.ablation_frames)
