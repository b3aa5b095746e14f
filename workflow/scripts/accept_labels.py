import pandas as pd

from segfly.labelling import LabelsMissing, accept_labels
from segfly.logs import logging_to
from segfly.taxonomy import Taxonomy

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
