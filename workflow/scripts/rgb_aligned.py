import pandas as pd

from segfly.cloud import read_ply
from segfly.logs import logging_to
from segfly.manifest import frame_poses
from segfly.register.scene import write_aligned
from segfly.survey import load_cameras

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
