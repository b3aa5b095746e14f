from pathlib import Path

import numpy as np
import pandas as pd

from segfly.base.io import write_table
from segfly.base.logs import logging_to
from segfly.geometry.cloud import read_ply
from segfly.recon.compare import camera_residuals, compare_clouds
from segfly.recon.imports import read_cloud

i = snakemake.input
with logging_to(snakemake.log[0]) as log:
    frames = pd.read_parquet(i.frames)
    residuals = camera_residuals(frames[frames.modality == "rgb"], i.poses)
    figures = compare_clouds(read_ply(i.points)["xyz"], read_cloud(i.reference))
    table = pd.DataFrame(
        [
            {
                "scene": snakemake.wildcards.scene,
                "reference": i.reference,
                **figures,
                "camera_gnss_median_m": float(np.median(residuals)),
                "camera_gnss_p90_m": float(np.percentile(residuals, 90)),
            }
        ]
    )
    write_table(Path(snakemake.output[0]).with_suffix(""), table)
    log.info("%s", table.to_dict("records"))
