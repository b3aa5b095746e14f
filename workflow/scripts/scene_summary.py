from pathlib import Path

import pandas as pd

from segfly.base.io import write_table
from segfly.base.logs import logging_to
from segfly.labels.labelling import scene_summary

i = snakemake.input
with logging_to(snakemake.log[0]) as log:
    coverage = pd.concat([pd.read_parquet(Path(d) / "coverage.parquet") for d in i.rendered], ignore_index=True)
    table = scene_summary(
        snakemake.wildcards.scene,
        pd.read_parquet(i.frames),
        pd.read_parquet(Path(i.manual) / "labels.parquet"),
        coverage,
        pd.read_parquet(Path(i.held_out) / "held_out.parquet"),
    )
    write_table(Path(snakemake.output[0]).with_suffix(""), table)
    log.info("%s: exported to %s", snakemake.wildcards.scene, ", ".join(i.exports))
