import pandas as pd

from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.synth.check import synth_check

with logging_to(snakemake.log[0]):
    synth_check(
        snakemake.input.survey,
        pd.read_parquet(snakemake.input.frames),
        Taxonomy.load(snakemake.params.taxonomy),
        snakemake.output[0],
        snakemake.params.frames_per_altitude,
    )
