from pathlib import Path

from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.cloud import read_ply
from segfly.inputs.survey import read_yaml
from segfly.labels.classified import ClassifiedCloudError, CloudSource, build_semantic_cloud

i, o, p = snakemake.input, snakemake.output, snakemake.params
with logging_to(snakemake.log[0], expected=(ClassifiedCloudError,)):
    build_semantic_cloud(
        CloudSource(**p.source),
        read_yaml(Path(i.survey) / "survey.yaml"),
        read_ply(i.points)["xyz"],
        Taxonomy.load(p.taxonomy),
        o.cloud,
        Path(o.report).with_suffix(""),
        snakemake.wildcards.scene,
        read_yaml(Path(i.source_survey) / "survey.yaml") if i.get("source_survey") else None,
    )
