from segfly.base.logs import logging_to
from segfly.inputs.dji.ingest import IngestSettings, ingest_folder

with logging_to(snakemake.log[0]):
    ingest_folder(
        snakemake.input[0],
        snakemake.output[0],
        snakemake.wildcards.scene,
        IngestSettings(cameras=snakemake.params.cameras),
    )
