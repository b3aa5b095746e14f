from pathlib import Path

import pandas as pd

from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.dataset.layout import MODALITY_DIRS, write_card, write_index
from segfly.dataset.stats import write_statistics

i, o = snakemake.input, snakemake.output
with logging_to(snakemake.log[0]):
    exported = pd.concat(map(pd.read_parquet, i.tables), ignore_index=True)
    root = Path(o.card).parent
    modality_of = {folder: modality for modality, folder in MODALITY_DIRS.items()}
    for path in o.metadata:
        write_index(exported[exported.modality == modality_of[Path(path).parent.name]], Path(path).parent)
    write_card(exported, root)
    write_statistics(
        exported,
        pd.concat(map(pd.read_parquet, i.frames)),
        root,
        Taxonomy.load(snakemake.params.taxonomy),
        o.statistics,
    )
