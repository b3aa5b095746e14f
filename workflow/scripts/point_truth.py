import numpy as np

from segfly.base.io import write_npy
from segfly.base.logs import logging_to
from segfly.evaluate.oracle import transfer_labels
from segfly.geometry.cloud import read_ply

with logging_to(snakemake.log[0]) as log:
    labels = transfer_labels(
        read_ply(snakemake.input.points)["xyz"],
        read_ply(snakemake.input.oracle)["xyz"],
        np.load(snakemake.input.oracle_labels),
        snakemake.params.max_distance_m,
    )
    write_npy(snakemake.output[0], labels)
    log.info("%d points, %.1f %% with a true class", len(labels), 100 * (labels > 0).mean())
