import pandas as pd

from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.inputs.preview import scene_previews
from segfly.labels.labelling import with_given_labels

p = snakemake.params
with logging_to(snakemake.log[0]):
    frames = pd.read_parquet(snakemake.input.frames)
    if p.labels_dir:  # a real scene: the labels as they are now, not as ingest found them
        frames = with_given_labels(frames, p.labels_dir)
    scene_previews(frames, Taxonomy.load(p.taxonomy), snakemake.output[0], p.frames_per_altitude)
