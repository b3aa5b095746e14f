from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.synth import SynthConfig
from segfly.synth.dji_folder import generate_dji_folder

with logging_to(snakemake.log[0]):
    generate_dji_folder(
        snakemake.output.images,
        snakemake.output.truth,
        snakemake.wildcards.scene,
        SynthConfig.from_dict(snakemake.params.settings),
        Taxonomy.load(snakemake.params.taxonomy),
        workers=snakemake.threads,
    )
