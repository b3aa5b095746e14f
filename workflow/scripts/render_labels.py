import pandas as pd

from segfly.cloud import read_ply
from segfly.confidence import POINT_FEATURES, ConfidenceModelError, modality_model
from segfly.logs import logging_to
from segfly.manifest import frame_poses
from segfly.render.frames import render_frames
from segfly.render.semantic import RenderSettings
from segfly.survey import load_cameras
from segfly.taxonomy import Taxonomy

w = snakemake.wildcards
with logging_to(snakemake.log[0], expected=(ConfidenceModelError,)):
    frames = pd.read_parquet(snakemake.input.frames)
    cloud = read_ply(snakemake.input.cloud)
    batch = frames[(frames.modality == w.modality) & (frames.altitude_m == int(w.alt))]
    cameras = load_cameras(snakemake.input.cameras)
    width = cameras[batch.camera_id.iloc[0]].width
    render_frames(
        cloud["xyz"],
        cloud["label"],
        batch,
        frame_poses(frames, pd.read_parquet(snakemake.input.poses)),
        cameras,
        RenderSettings.for_modality(w.modality, width, **snakemake.params.settings),
        Taxonomy.load(snakemake.params.taxonomy),
        snakemake.output[0],
        snakemake.threads,
        modality_model(snakemake.input.confidence, w.modality),
        {k: cloud[k] for k in POINT_FEATURES if k in cloud},
    )
