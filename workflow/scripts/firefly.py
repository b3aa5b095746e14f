from pathlib import Path

from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy

with logging_to(snakemake.log[0]):
    import torch

    from segfly.firefly import pipeline

    torch.set_num_threads(snakemake.threads)
    taxonomy = Taxonomy.load(snakemake.params.taxonomy)
    cfg = pipeline.FireflyConfig.from_workflow(
        snakemake.params.settings["section"], snakemake.params.settings["run"], taxonomy
    )
    root, stage, w = Path(snakemake.params.dataset), snakemake.params.stage, snakemake.wildcards
    start = snakemake.input.get("previous")
    previous = [*snakemake.input.rgb, *snakemake.input.thermal] if stage == "evaluate" else [start] if start else []
    pipeline.run_named(
        stage, root, snakemake.output[0], cfg, taxonomy, previous, w.get("labels", "pseudo"), w.get("regime", "adapted")
    )
