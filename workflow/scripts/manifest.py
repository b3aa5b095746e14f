import pandas as pd

from segfly.base.io import markdown_table, write_parquet, write_text
from segfly.base.logs import logging_to
from segfly.inputs.manifest import combine, summary

with logging_to(snakemake.log[0]) as log:
    frames = combine([pd.read_parquet(path) for path in snakemake.input])
    write_parquet(snakemake.output.frames, frames)
    write_text(snakemake.output.summary, markdown_table(summary(frames)))
    log.info("%d frames in %d scenes", len(frames), frames.scene.nunique())
