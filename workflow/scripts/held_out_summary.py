from pathlib import Path

from segfly.base.io import write_table
from segfly.base.logs import logging_to
from segfly.labels.labelling import gather_held_out

with logging_to(snakemake.log[0]):
    table = gather_held_out(snakemake.input)
    write_table(Path(snakemake.output[0]).with_suffix(""), table)
