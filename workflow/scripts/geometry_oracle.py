import pandas as pd

from segfly.base.logs import logging_to
from segfly.evaluate.oracle import write_oracle_geometry

with logging_to(snakemake.log[0]):
    write_oracle_geometry(
        snakemake.input.survey,
        pd.read_parquet(snakemake.input.frames),
        snakemake.output.points.rsplit("/", 1)[0],
        snakemake.params.voxel_m,
        snakemake.params.stride,
        snakemake.params.min_views,
    )
