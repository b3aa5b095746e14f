import pandas as pd
import yaml

from segfly.base.io import markdown_table, write_text
from segfly.base.logs import logging_to
from segfly.evaluate.confidence_scores import choose_and_fit

with logging_to(snakemake.log[0]) as log:
    samples = pd.concat([pd.read_parquet(p) for p in snakemake.input], ignore_index=True)
    models, comparisons = {}, []
    for modality, group in samples.groupby("modality", sort=False):
        model, comparison = choose_and_fit(group)
        models[modality] = model.to_dict()
        comparisons.append(comparison.assign(modality=modality))
        log.info("%s: %s", modality, comparison.to_dict("records"))
    scenes = ", ".join(sorted(samples.scene.unique()))
    header = (
        f"# Confidence model per modality (segfly.render.confidence.model), fitted by `snakemake confidence_fit` on\n"
        f"# {len(samples)} sampled labelled pixels of the synthetic scenes {scenes} (non-source frames):\n"
        "# the feature group of least held-out log loss (fit.md), its bins' logistic weights, then an\n"
        "# isotonic (PAV) map of the logistic probability to the measured accuracy.\n"
    )
    table = yaml.safe_dump(models, sort_keys=False, width=116, default_flow_style=None)
    write_text(snakemake.output.table, header + table)
    write_text(
        snakemake.output.comparison,
        "Held-out (two-fold by frame) scores of each feature group; the chosen "
        "one is refitted on all samples.\n\n" + markdown_table(pd.concat(comparisons, ignore_index=True)),
    )
