from pathlib import Path

import pandas as pd

from segfly.base.logs import logging_to
from segfly.geometry.cloud import read_ply
from segfly.geometry.icp import IcpSettings
from segfly.inputs.survey import load_cameras
from segfly.recon.dense import load_sparse
from segfly.register.scene import merged_cameras, register_scene

i = snakemake.input
with logging_to(snakemake.log[0]):
    frames = pd.read_parquet(i.frames)
    cameras = merged_cameras(frames, load_cameras(i.rgb_cameras), load_cameras(i.thermal_cameras))
    tie_points = load_sparse(frames, Path(i.thermal_model).parent, "thermal")[3].points()[0]
    register_scene(
        snakemake.wildcards.scene,
        read_ply(i.thermal_points)["xyz"],
        read_ply(i.rgb_points)["xyz"],
        pd.read_parquet(i.thermal_poses),
        cameras,
        Path(snakemake.output.poses).parent,
        IcpSettings(**snakemake.params.settings),
        tie_points,
    )
