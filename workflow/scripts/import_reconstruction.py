from pathlib import Path

import pandas as pd

from segfly.base.logs import logging_to
from segfly.inputs.survey import load_cameras
from segfly.recon.imports import write_import
from segfly.recon.mvs_cpu import MvsSettings

i = snakemake.input
with logging_to(snakemake.log[0]) as log:
    p = snakemake.params
    log.info(
        "%s",
        write_import(
            pd.read_parquet(i.frames),
            load_cameras(Path(i.survey) / "cameras.yaml"),
            i.cloud or None,
            i.poses,
            Path(snakemake.output.points).parent,
            p.voxel_m,
            MvsSettings(**p.mvs),
            p.work,
            snakemake.threads,
        ),
    )
