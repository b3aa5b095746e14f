import pandas as pd

from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.cloud import read_ply
from segfly.inputs.manifest import frame_poses
from segfly.inputs.survey import load_cameras
from segfly.render.frames import render_frames
from segfly.render.semantic import RenderSettings

i = snakemake.input
with logging_to(snakemake.log[0]):
    frames = pd.read_parquet(i.frames)
    rgb = frames[frames.modality == "rgb"]
    cloud = read_ply(i.cloud)
    cameras = load_cameras(i.cameras)
    # reference labels: the tight fill of RenderSettings.for_reference, so they stay where the classified cloud is
    settings = RenderSettings.for_reference(cameras[rgb.camera_id.iloc[0]].width, **snakemake.params.settings)
    render_frames(
        cloud["xyz"],
        cloud["label"],
        rgb,
        frame_poses(frames, pd.read_parquet(i.poses)),
        cameras,
        settings,
        Taxonomy.load(snakemake.params.taxonomy),
        snakemake.output[0],
        snakemake.threads,
    )
