from pathlib import Path

import pandas as pd

from segfly.base.logs import logging_to
from segfly.inputs.survey import focal_to_refine, load_cameras, pose_accuracy
from segfly.recon.gates import GateSettings
from segfly.recon.sfm import SfmSettings, write_sparse

with logging_to(snakemake.log[0]):
    survey = Path(snakemake.input.survey)
    write_sparse(
        pd.read_parquet(snakemake.input.frames),
        load_cameras(survey / "cameras.yaml"),
        snakemake.wildcards.modality,
        Path(snakemake.output.poses).parent,
        snakemake.params.work,
        SfmSettings(**snakemake.params.settings),
        snakemake.threads,
        accuracy=pose_accuracy(survey, snakemake.wildcards.modality),
        untrusted=focal_to_refine(survey / "cameras.yaml"),
        gates=GateSettings(**snakemake.params.gates) if snakemake.params.gates is not None else None,
    )
