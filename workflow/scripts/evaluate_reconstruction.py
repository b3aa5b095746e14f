from pathlib import Path

import pandas as pd

from segfly.base.io import write_table
from segfly.base.logs import logging_to
from segfly.evaluate.geometry_scores import evaluate
from segfly.geometry.cloud import read_ply
from segfly.inputs.survey import load_cameras

i, modality = snakemake.input, snakemake.wildcards.modality
with logging_to(snakemake.log[0]) as log:
    frames = pd.read_parquet(i.frames)
    camera_id = frames.camera_id[frames.modality == modality].iloc[0]
    table = evaluate(
        modality,
        frames,
        read_ply(i.points)["xyz"],
        pd.read_parquet(i.poses),
        load_cameras(i.cameras)[camera_id],
        load_cameras(Path(i.survey) / "cameras.yaml")[camera_id],
        read_ply(i.oracle)["xyz"],
        Path(i.survey),
    )
    for stage in ("sfm", "mvs"):
        table.loc[table.altitude_m == "all", f"{stage}_s"] = pd.read_csv(i[f"{stage}_benchmark"], sep="\t").s.iloc[0]
    table.insert(0, "scene", snakemake.wildcards.scene)
    write_table(Path(snakemake.output[0]).with_suffix(""), table)
    log.info("%s", table.to_dict("records"))
