import sys

sys.path.insert(0, f"{snakemake.scriptdir}/../../src")  # this checkout's segfly (see common.smk)

from pathlib import Path

import pandas as pd

from segfly.io import write_table
from segfly.logs import logging_to

with logging_to(snakemake.log[0]):
    tables = [pd.read_parquet(Path(d) / "transfer.parquet") for d in snakemake.input]
    write_table(Path(snakemake.output[0]).with_suffix(""), pd.concat(tables, ignore_index=True))
