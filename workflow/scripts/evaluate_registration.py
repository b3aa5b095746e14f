from pathlib import Path

import pandas as pd

from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.evaluate.alignment_scores import evaluate_registration
from segfly.geometry.cloud import read_ply
from segfly.inputs.manifest import frame_poses
from segfly.inputs.survey import load_cameras

i, p = snakemake.input, snakemake.params
with logging_to(snakemake.log[0]):
    frames = pd.read_parquet(i.frames)
    thermal = frames[frames.modality == "thermal"]
    stages = {
        "recorded": frame_poses(thermal),
        "sfm": frame_poses(thermal, pd.read_parquet(i.sfm_poses)),
        "registered": frame_poses(thermal, pd.read_parquet(i.thermal_poses)),
    }
    poses = frame_poses(frames, pd.concat([pd.read_parquet(i.rgb_poses), pd.read_parquet(i.thermal_poses)]))
    evaluate_registration(
        read_ply(i.points)["xyz"],
        frames,
        poses,
        load_cameras(i.cameras),
        stages,
        Path(i.survey),
        Taxonomy.load(p.taxonomy),
        snakemake.output[0],
        p.frames_per_altitude,
        p.check_frames,
    )
