from pathlib import Path

import numpy as np
import pandas as pd

from segfly.base.io import write_table
from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.evaluate.transfer_scores import SceneData, ablation, evaluate_scene, with_geometry
from segfly.geometry.cloud import read_ply
from segfly.inputs.manifest import frame_poses
from segfly.inputs.survey import load_cameras
from segfly.labels.lift import LiftSettings, class_prior, load_sources, voting_views
from segfly.render.semantic import RenderSettings

p, i = snakemake.params, snakemake.input
with logging_to(snakemake.log[0]) as log:
    taxonomy = Taxonomy.load(p.taxonomy)
    frames = pd.read_parquet(i.frames)
    cameras = load_cameras(i.cameras)
    poses = frame_poses(frames, pd.read_parquet(i.poses))
    if hasattr(i, "thermal_poses"):  # a registered scene's thermal frames are rendered with these
        poses = frame_poses(frames, pd.concat([pd.read_parquet(i.poses), pd.read_parquet(i.thermal_poses)]))
        cameras = {**cameras, **load_cameras(i.thermal_cameras)}
    listing = pd.read_parquet(i.listing)
    cloud = read_ply(i.cloud)
    sources = load_sources(
        listing, p.labels_dir, poses, cameras, dict(zip(frames.frame_id, frames.camera_id)), taxonomy
    )
    lift = LiftSettings(**p.lift)  # the trade-off's lifts vote as the lift rule's
    seen, how = voting_views(
        lift.visibility, i.visibility, p.correspondences, list(listing.frame_id), len(cloud["xyz"])
    )
    log.info("lift: %s", how)
    data = SceneData(
        Path(i.survey),
        frames,
        sources,
        list(listing.frame_id),
        cloud["xyz"],
        cloud["label"],
        poses,
        cameras,
        Path(p.labels_root),
        taxonomy,
        {
            m: RenderSettings.for_modality(m, cameras[g.camera_id.iloc[0]].width, **p.render[m])
            for m, g in frames.groupby("modality")
        },
        lift,
        class_prior(p.prior, taxonomy, sources),
        seen,
    )
    if p.get("ablation_only", False):  # rule rendering_ablation_scene: Table 4 at its scales, nothing else
        table = ablation(data, p.ablation_scales, p.ablation_frames)
        scene = frames.scene.iloc[0]
        write_table(Path(snakemake.output[0]) / "ablation", table.assign(scene=scene)[["scene", *table.columns]])
    else:
        oracle = None
        if hasattr(i, "oracle_points"):
            oracle = with_geometry(
                data,
                read_ply(i.oracle_points)["xyz"],
                frame_poses(frames, pd.read_parquet(i.oracle_poses)),
                load_cameras(Path(i.survey) / "cameras.yaml"),
            )
        evaluate_scene(
            data,
            snakemake.output[0],
            np.load(i.truth_labels),
            p.tradeoff_fractions,
            p.tradeoff_frames,
            oracle,
            p.ablation_scales,
            p.ablation_frames,
        )
