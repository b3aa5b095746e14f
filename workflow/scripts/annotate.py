from segfly.base.io import write_label
from segfly.base.logs import logging_to
from segfly.synth import truth

with logging_to(snakemake.log[0]):
    write_label(snakemake.output[0], truth.read_label(snakemake.input.survey, snakemake.wildcards.frame))
