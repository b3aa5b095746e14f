from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.dataset.export import export_cloud

with logging_to(snakemake.log[0]) as log:
    log.info(
        "%d points", export_cloud(snakemake.input[0], Taxonomy.load(snakemake.params.taxonomy), snakemake.output[0])
    )
