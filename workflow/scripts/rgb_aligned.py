import pandas as pd

from segfly.base.logs import logging_to
from segfly.geometry.cloud import read_ply
from segfly.inputs.manifest import frame_poses
from segfly.inputs.survey import load_cameras
from segfly.register.scene import write_aligned

i = snakemake.input
with logging_to(snakemake.log[0]):
    frames = pd.read_parquet(i.frames)
    poses = frame_poses(frames, pd.concat([pd.read_parquet(i.rgb_poses), pd.read_parquet(i.thermal_poses)]))
    batch = frames[(frames.modality == "thermal") & (frames.altitude_m == int(snakemake.wildcards.alt))]
    write_aligned(
        read_ply(i.points)["xyz"],
        frames,
        batch,
        poses,
        load_cameras(i.cameras),
        snakemake.params.warp,
        snakemake.output[0],
        snakemake.threads,
    )
