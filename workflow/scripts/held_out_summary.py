from pathlib import Path

from segfly.io import write_table
from segfly.labelling import gather_held_out
from segfly.logs import logging_to

with logging_to(snakemake.log[0]):
    table = gather_held_out(snakemake.input)
    write_table(Path(snakemake.output[0]).with_suffix(""), table)
