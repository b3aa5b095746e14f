import pandas as pd

from segfly.base.io import write_parquet, write_text
from segfly.base.logs import logging_to
from segfly.evaluate.warp_sweep import gather, sweep_markdown

with logging_to(snakemake.log[0]):
    cases, summary, preferred = gather([pd.read_parquet(path) for path in snakemake.input])
    write_parquet(snakemake.output.table, cases)
    write_text(snakemake.output.markdown, sweep_markdown(cases, summary, preferred))
