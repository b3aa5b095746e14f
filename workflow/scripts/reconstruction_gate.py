import pandas as pd

from segfly.base.logs import logging_to
from segfly.geometry.cloud import read_ply
from segfly.recon.gates import GateError, GateSettings, write_gate

i = snakemake.input
with logging_to(snakemake.log[0], expected=(GateError,)):
    write_gate(
        i.summary,
        read_ply(i.points)["xyz"],
        pd.read_parquet(i.poses),
        snakemake.output[0],
        GateSettings(**snakemake.params.settings),
        snakemake.params.accept_poor,
        snakemake.params.mvs,
        [a for a in pd.read_parquet(i.dense_report).attempt if a != "as configured"],
    )
