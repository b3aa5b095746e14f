from pathlib import Path

import pandas as pd

from segfly.base.io import unchanged_during, write_html_tables, write_table
from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.cloud import read_ply
from segfly.inputs.manifest import frame_poses
from segfly.inputs.survey import load_cameras
from segfly.labels.lift import LiftSettings, class_prior, load_sources, voting_views
from segfly.render.confidence.selfcheck import (
    SelfcheckSettings,
    held_out_scores,
    labelled_share,
    selfcheck_summary,
    strata_weights,
)
from segfly.render.semantic import RenderSettings

p, i = snakemake.params, snakemake.input
scene = snakemake.wildcards.scene
with logging_to(snakemake.log[0]) as log:
    taxonomy = Taxonomy.load(p.taxonomy)
    settings = SelfcheckSettings(**p.settings)
    frames = pd.read_parquet(i.frames)
    points = read_ply(i.points)["xyz"]
    cameras = load_cameras(i.cameras)
    poses = frame_poses(frames, pd.read_parquet(i.poses))
    listing = pd.read_parquet(i.listing)
    # The sources as the lift rule reads them; a label edited mid-job fails it (see io.unchanged_during).
    with unchanged_during(Path(p.labels_dir) / f"{f}.png" for f in listing.frame_id):
        sources = load_sources(
            listing, p.labels_dir, poses, cameras, dict(zip(frames.frame_id, frames.camera_id)), taxonomy
        )
    modality_of = dict(zip(frames.frame_id, frames.modality))
    render = {
        m: RenderSettings.for_modality(m, cameras[g.camera_id.iloc[0]].width, **p.render[m])
        for m, g in frames.groupby("modality")
    }
    per_frame = pd.DataFrame(columns=["frame_id", "accuracy", "fwmiou", "pixels", "uncovered", "accuracy_in_sample"])
    matrices, tallies, in_sample, in_sample_tallies = [], [], None, None
    if len(sources) < 2:
        log.warning(
            "scene %s: the self-check needs at least 2 source frames, the annotation list has %d; "
            "its estimate is left empty",
            scene,
            len(sources),
        )
    else:
        lift = LiftSettings(**p.lift)  # votes and tie-break as the lift rule's
        seen, how = voting_views(lift.visibility, i.visibility, p.correspondences, list(listing.frame_id), len(points))
        log.info("lift: %s", how)
        per_frame, matrices, tallies, in_sample, in_sample_tallies = held_out_scores(
            points,
            sources,
            list(listing.frame_id),
            modality_of,
            render,
            taxonomy,
            class_prior(p.prior, taxonomy, sources),
            lift,
            settings.max_sources,
            seen,
            snakemake.threads,
        )
    targets = frames[(frames.modality == "rgb") & ~frames.frame_id.isin(listing.frame_id)]
    rendered = pd.concat([pd.read_parquet(Path(d) / "coverage.parquet") for d in i.rendered], ignore_index=True)
    coverage = labelled_share(rendered, targets)
    log.info("coverage: %.4f of the %d non-source RGB frames' pixels are labelled", coverage, len(targets))
    weights = strata_weights([Path(d) / "strata.parquet" for d in i.rendered], targets.frame_id)
    flown = sorted({int(a) for a in frames.altitude_m[frames.frame_id.isin(listing.frame_id)]})
    altitude = f"{flown[0]}m" if len(flown) == 1 else "combined"  # the sources' (source selection's) altitude
    summary = selfcheck_summary(
        scene,
        per_frame,
        matrices,
        len(sources),
        taxonomy.segfly_ids,
        settings,
        coverage,
        altitude,
        tallies,
        weights,
        in_sample,
        in_sample_tallies,
    )
    out = Path(snakemake.output.summary).parent
    write_table(out / "frames", per_frame.assign(scene=scene)[["scene", *per_frame.columns]])
    write_table(out / "selfcheck", summary)
    write_html_tables(
        snakemake.output.html,
        f"{scene}: leave-one-source-out self-check",
        {"estimate": summary, "held-out source frames": per_frame},
    )
    log.info("self-check of %s: %s", scene, summary.iloc[0].to_dict())
