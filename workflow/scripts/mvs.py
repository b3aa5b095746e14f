from pathlib import Path

import pandas as pd

from segfly.base.logs import logging_to
from segfly.recon.dense import write_dense
from segfly.recon.gates import GateSettings
from segfly.recon.mvs_cpu import MvsSettings

with logging_to(snakemake.log[0]) as log:
    report = write_dense(
        pd.read_parquet(snakemake.input.frames),
        Path(snakemake.input.model).parent,
        snakemake.wildcards.modality,
        Path(snakemake.output.points).parent,
        snakemake.params.work,
        snakemake.params.method,
        MvsSettings(**snakemake.params.settings),
        snakemake.threads,
        GateSettings(**snakemake.params.gates) if snakemake.params.gates is not None else None,
    )
    log.info("%s", report)
