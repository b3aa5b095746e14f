import pandas as pd

from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.cloud import read_ply
from segfly.inputs.manifest import frame_poses
from segfly.inputs.survey import load_cameras
from segfly.render.confidence.evidence import POINT_FEATURES
from segfly.render.confidence.model import ConfidenceModelError, modality_model
from segfly.render.frames import render_frames
from segfly.render.semantic import RenderSettings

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
