import sys

sys.path.insert(0, f"{snakemake.scriptdir}/../../src")  # this checkout's segfly (see common.smk)

from pathlib import Path

from segfly.logs import logging_to
from segfly.taxonomy import Taxonomy

with logging_to(snakemake.log[0]):
    import torch

    from segfly.firefly import pipeline

    torch.set_num_threads(snakemake.threads)
    taxonomy = Taxonomy.load(snakemake.params.taxonomy)
    cfg = pipeline.FireflyConfig.from_workflow(snakemake.params.settings["section"], snakemake.params.settings["run"],
                                               taxonomy)
    root, out, w = Path(snakemake.input.statistics).parent, snakemake.output[0], snakemake.wildcards
    if snakemake.rule == "train_firefly_rgb":
        pipeline.train_rgb(root, out, cfg, w.labels)
    elif snakemake.rule == "adapt_firefly_rgbt":
        pipeline.adapt_rgbt(root, snakemake.input.previous, out, cfg)
    elif snakemake.rule == "finetune_firefly_thermal" and w.regime == "fusion":
        pipeline.train_fusion(root, snakemake.input.previous, out, cfg)
    elif snakemake.rule == "finetune_firefly_thermal":
        pipeline.finetune_thermal(root, snakemake.input.previous, out, cfg, w.regime)
    else:
        rgb = {Path(d).name.removeprefix("rgb_"): d for d in snakemake.input.rgb}
        thermal = {Path(d).name.removeprefix("thermal_"): d for d in snakemake.input.thermal}
        pipeline.evaluate_firefly(root, rgb, thermal, out, cfg, taxonomy)
