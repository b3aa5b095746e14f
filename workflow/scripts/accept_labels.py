import pandas as pd

from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.labels.labelling import LabelsMissing, accept_labels

i, p = snakemake.input, snakemake.params
with logging_to(snakemake.log[0], expected=(LabelsMissing,)):
    accept_labels(
        snakemake.wildcards.scene,
        pd.read_parquet(i.frames),
        pd.read_parquet(i.listing),
        p.labels_dir,
        Taxonomy.load(p.taxonomy),
        snakemake.output[0],
        p.listing_csv,
        i.pack,
        p.lifted,
    )
