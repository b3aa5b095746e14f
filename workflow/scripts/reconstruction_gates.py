from segfly.base.logs import logging_to
from segfly.recon.gates import write_gate_table

with logging_to(snakemake.log[0]):
    write_gate_table(list(snakemake.input), snakemake.output[0])
