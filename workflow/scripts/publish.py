from pathlib import Path

from segfly.base.logs import logging_to
from segfly.dataset.publish import publish

with logging_to(snakemake.log[0]):
    publish(Path(snakemake.input.card).parent, snakemake.output[0], snakemake.params.name)
