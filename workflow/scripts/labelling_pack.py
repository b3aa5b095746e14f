import pandas as pd

from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.labels.labelling import write_pack

i, p = snakemake.input, snakemake.params
with logging_to(snakemake.log[0]) as log:
    n = write_pack(
        pd.read_parquet(i.frames),
        pd.read_parquet(i.listing),
        p.labels_dir,
        Taxonomy.load(p.taxonomy),
        snakemake.output[0],
    )
    log.info("%s: %d frames to label in %s", snakemake.wildcards.scene, n, snakemake.output[0])
