from pathlib import Path

import numpy as np
import pandas as pd

from segfly.base.io import unchanged_during, write_table
from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.cloud import read_ply, write_ply
from segfly.inputs.manifest import frame_poses
from segfly.inputs.survey import load_cameras
from segfly.labels.lift import LiftSettings, class_prior, labels_from_votes, load_sources, vote, voting_views
from segfly.render.confidence.evidence import point_evidence

p = snakemake.params
with logging_to(snakemake.log[0]) as log:
    taxonomy = Taxonomy.load(p.taxonomy)
    frames = pd.read_parquet(snakemake.input.frames)
    points = read_ply(snakemake.input.points)["xyz"]
    cameras = load_cameras(snakemake.input.cameras)
    poses = frame_poses(frames, pd.read_parquet(snakemake.input.poses))
    listing = pd.read_parquet(snakemake.input.listing)
    # A label edited mid-job fails it, so the next run lifts the new version (see io.unchanged_during).
    with unchanged_during(Path(p.labels_dir) / f"{f}.png" for f in listing.frame_id):
        sources = load_sources(
            listing, p.labels_dir, poses, cameras, dict(zip(frames.frame_id, frames.camera_id)), taxonomy
        )
        settings = LiftSettings(**p.settings)
        seen, how = voting_views(
            settings.visibility, snakemake.input.visibility, p.correspondences, list(listing.frame_id), len(points)
        )
        log.info("lift: %s; ties by the class prior %s", how, p.prior)
        class_ids = np.asarray(taxonomy.ids[1:], np.int64)  # lift() in two steps: the votes feed the confidence
        votes = vote(points, sources, class_ids, settings, seen)
        prior, neighbours = class_prior(p.prior, taxonomy, sources), {}
        labels, stats = labels_from_votes(points, votes, class_ids, prior, settings, neighbours=neighbours)
        stats = {
            "votes_through": "zbuffer" if seen is None else "correspondences",
            "class_prior": p.prior if isinstance(p.prior, str) else "list",
            **stats,
        }
    # Per point what segfly.render.confidence.model reads: votes, vote margin, kNN distance, neighbour agreement.
    write_ply(
        snakemake.output.cloud,
        points,
        label=labels,
        extra=point_evidence(points, votes, labels, settings.denoise_k, neighbours),
    )
    write_table(
        Path(snakemake.output.stats).with_suffix(""),
        pd.DataFrame([{"scene": snakemake.wildcards.scene, "sources": len(sources), **stats}]),
    )
    log.info("lifted %s", stats)
