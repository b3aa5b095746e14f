from pathlib import Path

import pandas as pd

from segfly.base.io import write_parquet
from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.evaluate.confidence_scores import frame_samples
from segfly.geometry.cloud import read_ply
from segfly.inputs.manifest import frame_poses
from segfly.inputs.survey import load_cameras
from segfly.render.confidence.evidence import POINT_FEATURES
from segfly.render.semantic import RenderSettings

i, p, w = snakemake.input, snakemake.params, snakemake.wildcards
with logging_to(snakemake.log[0]):
    frames = pd.read_parquet(i.frames)
    cloud = read_ply(i.cloud)
    sources = set(pd.read_parquet(i.listing).frame_id)
    batch = frames[(frames.modality == w.modality) & ~frames.frame_id.isin(sources)]
    cameras = load_cameras(i.cameras)
    settings = RenderSettings.for_modality(w.modality, cameras[batch.camera_id.iloc[0]].width, **p.settings)
    evidence = {k: cloud[k] for k in POINT_FEATURES} if all(k in cloud for k in POINT_FEATURES) else None
    samples = frame_samples(
        cloud["xyz"],
        cloud["label"],
        evidence,
        batch,
        frame_poses(frames, pd.read_parquet(i.poses)),
        cameras,
        settings,
        Path(i.survey),
        Taxonomy.load(p.taxonomy),
        p.fit["fit_frames"],
        p.fit["fit_pixels"],
        threads=snakemake.threads,
    )
    write_parquet(snakemake.output[0], samples.assign(scene=w.scene, modality=w.modality))
