from pathlib import Path

import pandas as pd

from segfly.base.logs import logging_to
from segfly.geometry.cloud import read_ply
from segfly.inputs.survey import load_cameras
from segfly.labels.select import LabelSourceMissing, write_selection

with logging_to(snakemake.log[0], expected=(LabelSourceMissing,)) as log:
    summary = write_selection(
        pd.read_parquet(snakemake.input.frames),
        read_ply(snakemake.input.points)["xyz"],
        load_cameras(snakemake.input.cameras),
        Path(snakemake.output.listing).parent,
        snakemake.params.cell_m,
        snakemake.params.altitude_m,
        snakemake.params.cells_over,
        snakemake.params.needs,
    )
    log.info("%s", summary.to_dict("records"))
