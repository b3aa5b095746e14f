import sys

sys.path.insert(0, f"{snakemake.scriptdir}/../../src")  # this checkout's segfly (see common.smk)

from pathlib import Path

import pandas as pd

from segfly.export import write_metadata
from segfly.logs import logging_to
from segfly.stats import write_statistics
from segfly.taxonomy import Taxonomy

i = snakemake.input
with logging_to(snakemake.log[0]):
    exported = []
    for path in snakemake.output.metadata:
        folder = Path(path).parent
        exported.append(write_metadata([d for d in i.exports if Path(d).parent == folder], path))
    write_statistics(pd.concat(exported, ignore_index=True), pd.concat(map(pd.read_parquet, i.frames)),
                     Path(snakemake.output.metadata[0]).parent.parent, Taxonomy.load(snakemake.params.taxonomy),
                     snakemake.output.statistics)
