from pathlib import Path

import pandas as pd

from segfly.base.logs import logging_to
from segfly.register.feature_check import FeatureCheckSettings, write_feature_check

i, p = snakemake.input, snakemake.params
with logging_to(snakemake.log[0]):
    frames = pd.read_parquet(i.frames)
    aligned_dir = {Path(d).name: Path(d) for d in i.aligned}  # .../rgb_aligned/<alt>m
    write_feature_check(
        frames[frames.modality == "thermal"],
        lambda altitude_m: aligned_dir[f"{altitude_m}m"],
        snakemake.output[0],
        FeatureCheckSettings.from_dict(p.settings),
        p.check_frames,
    )
