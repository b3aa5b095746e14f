from pathlib import Path

import pandas as pd

from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.dataset.layout import write_card, write_class_files, write_indices
from segfly.dataset.stats import write_statistics

i, o = snakemake.input, snakemake.output
with logging_to(snakemake.log[0]):
    exported = pd.concat(map(pd.read_parquet, i.tables), ignore_index=True)
    root, taxonomy = Path(o.card).parent, Taxonomy.load(snakemake.params.taxonomy)
    stats = write_statistics(exported, pd.concat(map(pd.read_parquet, i.frames)), root, taxonomy, o.statistics)
    write_indices(stats.frames, root, snakemake.params.splits)
    write_class_files(taxonomy, root)
    write_card(stats.frames, stats.frequencies, taxonomy, root)
