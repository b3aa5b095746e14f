from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.synth import SynthConfig, generate_survey

with logging_to(snakemake.log[0]):
    generate_survey(
        snakemake.output[0],
        snakemake.wildcards.scene,
        SynthConfig.from_dict(snakemake.params.settings),
        Taxonomy.load(snakemake.params.taxonomy),
        workers=snakemake.threads,
    )
