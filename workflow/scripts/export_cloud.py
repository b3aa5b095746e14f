from segfly.export import export_cloud
from segfly.logs import logging_to
from segfly.taxonomy import Taxonomy

with logging_to(snakemake.log[0]) as log:
    log.info(
        "%d points", export_cloud(snakemake.input[0], Taxonomy.load(snakemake.params.taxonomy), snakemake.output[0])
    )
