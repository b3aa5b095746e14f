from pathlib import Path

import pandas as pd

from segfly.labelling import write_held_out
from segfly.logs import logging_to
from segfly.taxonomy import Taxonomy

i, p = snakemake.input, snakemake.params
with logging_to(snakemake.log[0]):
    write_held_out(
        snakemake.wildcards.scene,
        pd.read_parquet(Path(i.manual) / "labels.parquet"),
        i.manual,
        p.rendered_dir,
        Taxonomy.load(p.taxonomy),
        snakemake.output[0],
    )
