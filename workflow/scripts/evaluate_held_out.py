from pathlib import Path

import pandas as pd

from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.labels.labelling import write_held_out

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
