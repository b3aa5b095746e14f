from pathlib import Path

from segfly.base.io import write_table
from segfly.base.logs import logging_to
from segfly.register.feature_check import gather_within

with logging_to(snakemake.log[0]):
    write_table(Path(snakemake.output[0]).with_suffix(""), gather_within([Path(d) for d in snakemake.input]))
