from pathlib import Path

import pandas as pd

from segfly.base.io import write_table
from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.evaluate.confidence_scores import confidence_plot, confidence_tables

i, p, o = snakemake.input, snakemake.params, snakemake.output
with logging_to(snakemake.log[0]):
    scenes = []
    for frames_path, listing_path in zip(i.frames, i.listings):
        frames = pd.read_parquet(frames_path)
        scene = frames.scene.iloc[0]
        sources = set(pd.read_parquet(listing_path).frame_id)
        scenes.append(
            (scene, frames[~frames.frame_id.isin(sources)], Path(frames_path).parent / "labels", Path(p.surveys[scene]))
        )
    tables = confidence_tables(scenes, Taxonomy.load(p.taxonomy), p.bins, snakemake.threads)
    for name in ("calibration", "reliability", "coverage"):
        write_table(Path(o[name]).with_suffix(""), tables[name])
    confidence_plot(tables, o.plot)
