from segfly.dji.ingest import IngestSettings, ingest_folder
from segfly.logs import logging_to

with logging_to(snakemake.log[0]):
    ingest_folder(
        snakemake.input[0],
        snakemake.output[0],
        snakemake.wildcards.scene,
        IngestSettings(cameras=snakemake.params.cameras),
    )
