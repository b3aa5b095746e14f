from segfly.base.io import write_parquet
from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.inputs.manifest import scene_manifest

p = snakemake.params
with logging_to(snakemake.log[0]) as log:
    frames = scene_manifest(
        snakemake.wildcards.scene,
        p.survey,
        Taxonomy.load(p.taxonomy),
        p.split,
        p.season,
        p.environment,
        decode_images=p.decode_images,
        threads=snakemake.threads,
    )
    write_parquet(snakemake.output[0], frames)
    log.info(
        "%s: %d frames, %d with manual labels", snakemake.wildcards.scene, len(frames), int(frames.is_manual.sum())
    )
