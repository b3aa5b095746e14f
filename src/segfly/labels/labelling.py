"""The labelling loop of a real scene: the pack a person labels from, the labels they give back, and the
score of the frames they labelled beyond the annotation list.

1. ``write_pack``: ``sources/to_label/`` holds the images of the annotation list (linked, never copied),
   ``to_label.csv`` (frame, image, where its label goes), ``legend.csv`` (class id, name, colour) and
   ``legend.png``.
2. ``accept_labels``: every PNG in the scene's labels folder, read as class ids by
   :func:`segfly.inputs.labels_io.read_label_file` (colour PNGs in the taxonomy's palette converted), checked
   against its frame's size and written as an id PNG at full resolution. Frames of the list without a
   label stop the scene with :class:`LabelsMissing`, whose message says how many, which file lists
   them, where the labels go, and then to rerun.
3. ``score_held_out``: labelled frames *not* on the list are never lifted; their pseudo labels are
   scored against them (the paper's Table 3 protocol: accuracy, FWmIoU, per-class IoU, per modality and
   altitude). Frames of one flight are correlated, so the table also gives the spread across frames:
   ``accuracy_se`` is the standard error of the per-frame accuracies.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd

from segfly.base.io import (
    link,
    read_image,
    unchanged_during,
    write_csv,
    write_label,
    write_parquet,
    write_table,
    write_text,
)
from segfly.base.metrics import EDGE_DISTANCE_BINS_PX, EDGE_TOLERANCES_PX, boundary_f, confusion, edge_counts, scores
from segfly.base.taxonomy import Taxonomy
from segfly.inputs.labels_io import label_files, read_label_file
from segfly.inputs.preview import legend

log = logging.getLogger(__name__)

ROLES = ("source", "held_out")


class LabelsMissing(RuntimeError):
    """Frames of the annotation list have no manual label yet (a user action, not a failure)."""


def legend_table(taxonomy: Taxonomy) -> pd.DataFrame:
    """The classes a label may use: id, name, colour (r, g, b and hex, as annotation tools take it)."""
    return pd.DataFrame(
        [
            {
                "id": c.id,
                "name": c.name,
                "r": c.color[0],
                "g": c.color[1],
                "b": c.color[2],
                "hex": "#{:02x}{:02x}{:02x}".format(*c.color),
            }
            for c in taxonomy.classes
        ]
    )


def write_pack(
    frames: pd.DataFrame, listing: pd.DataFrame, labels_dir: str | Path, taxonomy: Taxonomy, out_dir: str | Path
) -> int:
    """The labelling pack of one scene in ``out_dir``; returns the number of frames to label."""
    out_dir, labels_dir = Path(out_dir), Path(labels_dir)
    images = frames.set_index("frame_id").image_path
    rows = []
    for frame_id in listing.frame_id:
        image = Path(images[frame_id])
        link(image, out_dir / "images" / f"{frame_id}{image.suffix.lower()}")
        rows.append(
            {
                "frame_id": frame_id,
                "image": f"images/{frame_id}{image.suffix.lower()}",
                "label": str(labels_dir / f"{frame_id}.png"),
            }
        )
    write_csv(out_dir / "to_label.csv", pd.DataFrame(rows, columns=["frame_id", "image", "label"]))
    write_csv(out_dir / "legend.csv", legend_table(taxonomy))
    legend(taxonomy, [int(c.id) for c in taxonomy.classes], out_dir / "legend.png")
    write_text(
        out_dir / "README.md",
        (
            f"# Frames to label\n\n{len(rows)} images in `images/`, listed in `to_label.csv`. Label each as a PNG of "
            f"the image's size named `<frame_id>.png`, either single-channel class ids or RGB in the colours of "
            f"`legend.csv` (`legend.png`), put it into `{labels_dir}/` and rerun the workflow. Frames labelled "
            f"beyond this list are held out: never lifted, their pseudo labels are scored against them.\n"
        ),
    )
    return len(rows)


def missing_message(
    scene: str, missing: list[str], listed: int, listing_csv: str | Path, pack_dir: str | Path, labels_dir: str | Path
) -> str:
    """The one message that stops a scene whose listed frames are not all labelled."""
    legend_csv = Path(pack_dir) / "legend.csv"
    where = (
        f"put one PNG per frame named <frame_id>.png (class ids, or the colours of {legend_csv}) "
        f"into {labels_dir}/, then rerun"
    )
    if len(missing) == listed:
        return (
            f"scene {scene}: {listed} frames need manual labels before lifting: {listing_csv} lists them, "
            f"{pack_dir}/ holds their images and the class legend; {where}"
        )
    return (
        f"scene {scene}: {len(missing)} of the {listed} frames in {listing_csv} still need a manual label "
        f"({', '.join(missing)}); images and legend in {pack_dir}/; {where}"
    )


def given_labels(labels_dir: str | Path) -> dict[str, Path]:
    """frame_id -> label file of every PNG in ``labels_dir`` (none when the folder does not exist)."""
    return {p.stem: p for p in label_files(labels_dir) if p.suffix.lower() == ".png"}


def with_given_labels(frames: pd.DataFrame, labels_dir: str | Path) -> pd.DataFrame:
    """The manifest's frames with ``label_path`` / ``is_manual`` of the labels in ``labels_dir`` as they are now
    (the manifest holds those of ingest time; previews show the present ones)."""
    given = given_labels(labels_dir)
    paths = [str(given[f]) if f in given else None for f in frames.frame_id]
    return frames.assign(label_path=paths, is_manual=[p is not None for p in paths])


def accept_labels(
    scene: str,
    frames: pd.DataFrame,
    listing: pd.DataFrame,
    labels_dir: str | Path,
    taxonomy: Taxonomy,
    out_dir: str | Path,
    listing_csv: str | Path,
    pack_dir: str | Path,
    lifted: bool = True,
) -> pd.DataFrame:
    """Every given label as an id PNG in ``out_dir`` and ``labels.parquet`` (frame, modality, altitude, role).

    Raises :class:`LabelsMissing` (nothing written) while a listed frame has no label; ValueError naming the
    file for a label of an unknown frame, of the wrong size, or with classes or colours not in the taxonomy.
    A scene whose labels are not ``lifted`` (semantic.source: cloud) needs none: every given label is held out.
    """
    not_png = [p for p in label_files(labels_dir) if p.suffix.lower() != ".png"]
    if not_png:  # a JPEG's compression smears the class ids and colours at every edge
        more = f" (and {len(not_png) - 1} more)" if len(not_png) > 1 else ""
        raise ValueError(
            f"{not_png[0]}{more}: labels must be PNG files (8-bit class ids, or colours of the taxonomy's palette); "
            "save it as PNG from the labelling tool"
        )
    given = given_labels(labels_dir)
    missing = [f for f in listing.frame_id if f not in given]
    if not lifted:
        listing, missing = listing.iloc[:0], []
        log.info(
            "scene %s: its labels come from a classified cloud, not from lifting: none is needed, the %d given "
            "are held out and scored",
            scene,
            len(given),
        )
    if missing:
        raise LabelsMissing(missing_message(scene, missing, len(listing), listing_csv, pack_dir, labels_dir))
    by_id = frames.set_index("frame_id")
    unknown = sorted(set(given) - set(by_id.index))
    if unknown:
        raise ValueError(
            f"{given[unknown[0]]}: label of frame {unknown[0]}, which scene {scene} does not have"
            + (f" (and {len(unknown) - 1} more)" if len(unknown) > 1 else "")
        )
    with unchanged_during(given.values()):  # an edit mid-read fails the job, so the next run reads it
        labels = {
            f: read_label_file(path, taxonomy, (int(by_id.loc[f, "width"]), int(by_id.loc[f, "height"])))
            for f, path in given.items()
        }
    out_dir = Path(out_dir)
    listed = set(listing.frame_id)
    for frame_id, ids in labels.items():
        write_label(out_dir / f"{frame_id}.png", ids)
    table = pd.DataFrame(
        {
            "frame_id": pd.Series(list(labels), dtype=object),
            "modality": pd.Series([by_id.loc[f, "modality"] for f in labels], dtype=object),
            "altitude_m": pd.Series([int(by_id.loc[f, "altitude_m"]) for f in labels], dtype="int64"),
            "role": ["source" if f in listed else "held_out" for f in labels],
            "given": [str(given[f]) for f in labels],
        }
    )
    write_parquet(out_dir / "labels.parquet", table)
    log.info(
        "scene %s: %d manual labels (%d on the annotation list, %d held out)",
        scene,
        len(table),
        int((table.role == "source").sum()),
        int((table.role == "held_out").sum()),
    )
    return table


def _edge_figures(edges: dict) -> dict:
    """The boundary F-score at each of EDGE_TOLERANCES_PX, and the accuracy at most the first of
    EDGE_DISTANCE_BINS_PX from a manual label's class edge and beyond the last (summed edge_counts)."""
    row = {f"boundary_f{tol}px": float(f) for tol, f in zip(EDGE_TOLERANCES_PX, boundary_f(edges["boundary"]))}
    (near_right, near), (far_right, far) = edges["distance"][0], edges["distance"][-1]
    row[f"accuracy_within_{EDGE_DISTANCE_BINS_PX[0]}px_of_edge"] = near_right / near if near else np.nan
    row[f"accuracy_beyond_{EDGE_DISTANCE_BINS_PX[-1]}px"] = far_right / far if far else np.nan
    return row


def _score_row(matrix: np.ndarray, per_frame: list[float], ids: list[int], taxonomy: Taxonomy, **keys) -> dict:
    s = scores(matrix, ids)
    n = len(per_frame)
    labelled = matrix[:-1].sum() / matrix.sum() if matrix.sum() else np.nan  # not predicted 0 (or other)
    row = {
        **keys,
        "frames": n,
        "accuracy": s.accuracy,
        "fwmiou": s.fwmiou,
        "pixels": s.pixels,
        "labelled_share": float(labelled),
        "accuracy_se": float(np.std(per_frame, ddof=1) / np.sqrt(n)) if n > 1 else np.nan,
        "majority_accuracy": max(s.frequency.values()) if s.pixels else np.nan,
    }
    row.update({f"iou_{taxonomy.name_of(i)}": s.iou[i] for i in ids})
    row.update({f"pixels_{taxonomy.name_of(i)}": int(matrix[:, k].sum()) for k, i in enumerate(ids)})
    return row


def score_held_out(
    manual: pd.DataFrame, manual_dir: str | Path, rendered_dir: str | Path, taxonomy: Taxonomy
) -> pd.DataFrame:
    """Pseudo labels (``rendered_dir/<modality>/<alt>m/<frame>.png``) of the held-out frames against their
    manual labels, per modality and altitude plus a combined row per modality: accuracy, FWmIoU and each class's
    IoU, the boundary F-score and the accuracy at and away from the manual labels' class edges; empty without
    held-out frames."""
    ids = taxonomy.segfly_ids
    held = manual[manual.role == "held_out"]
    rows = []
    for modality, group in held.groupby("modality"):
        total, every, all_edges = 0, [], None
        for alt, frames in group.groupby("altitude_m"):
            matrices, edges = [], None
            for row in frames.itertuples(index=False):
                truth = taxonomy.to_segfly(read_image(Path(manual_dir) / f"{row.frame_id}.png", grayscale=True))
                pseudo = read_image(Path(rendered_dir) / modality / f"{alt}m" / f"{row.frame_id}.png", grayscale=True)
                pseudo = taxonomy.to_segfly(pseudo)
                matrices.append(confusion(truth, pseudo, ids))
                edges = _summed(edges, edge_counts(truth, pseudo))
            per_frame = [scores(m, ids).accuracy for m in matrices if m.sum()]
            keys = dict(modality=modality, altitude=f"{alt}m")
            rows.append({**_score_row(sum(matrices), per_frame, ids, taxonomy, **keys), **_edge_figures(edges)})
            total, every, all_edges = total + sum(matrices), every + per_frame, _summed(all_edges, edges)
        keys = dict(modality=modality, altitude="combined")
        rows.append({**_score_row(total, every, ids, taxonomy, **keys), **_edge_figures(all_edges)})
    return pd.DataFrame(rows)


def _summed(a: dict | None, b: dict) -> dict:
    return b if a is None else {k: a[k] + b[k] for k in a}


def write_held_out(
    scene: str,
    manual: pd.DataFrame,
    manual_dir: str | Path,
    rendered_dir: str | Path,
    taxonomy: Taxonomy,
    out_dir: str | Path,
) -> pd.DataFrame:
    """``held_out.{md,parquet}`` in ``out_dir``: :func:`score_held_out` with the scene named (no rows, and
    the reason in the log, while no frame beyond the annotation list is labelled)."""
    table = score_held_out(manual, manual_dir, rendered_dir, taxonomy)
    if table.empty:
        log.warning(
            "scene %s: no labelled frame beyond the annotation list, so none is held out to score the "
            "pseudo labels against; label a few more frames (see docs/real-surveys.md) to measure them",
            scene,
        )
        table = pd.DataFrame(columns=["modality", "altitude", "frames", "accuracy", "fwmiou", "pixels"])
    table.insert(0, "scene", scene)
    write_table(Path(out_dir) / "held_out", table)
    return table


def gather_held_out(folders) -> pd.DataFrame:
    """The held-out scores of every real scene (``held_out.parquet`` in each of ``folders``) in one table; the
    columns of a scene without held-out frames only when no scene has any."""
    tables = [pd.read_parquet(Path(f) / "held_out.parquet") for f in folders]
    scored = [t for t in tables if len(t)]
    if scored:
        return pd.concat(scored, ignore_index=True)
    return tables[0].iloc[:0] if tables else pd.DataFrame(columns=["scene", "modality", "altitude", "accuracy"])


def manual_label_files(labels_dir: str | Path, listing: pd.DataFrame) -> dict[str, Path]:
    """frame_id -> manual label the export uses: every accepted label of a real scene (``labels.parquet`` in
    ``labels_dir``, held-out frames included), else the listed frames' (a synthetic scene's annotations)."""
    accepted = Path(labels_dir) / "labels.parquet"
    frame_ids = pd.read_parquet(accepted).frame_id if accepted.exists() else listing.frame_id
    return {f: Path(labels_dir) / f"{f}.png" for f in frame_ids}


def scene_summary(
    scene: str, frames: pd.DataFrame, manual: pd.DataFrame, coverage: pd.DataFrame, held_out: pd.DataFrame
) -> pd.DataFrame:
    """What a real scene got, per modality and altitude: frames, manual labels (on the list / held out),
    the pseudo labels' mean labelled share, and the held-out accuracy where frames were held out."""
    counts = frames.groupby(["modality", "altitude_m"]).size().rename("frames")
    roles = manual.groupby(["modality", "altitude_m", "role"]).size().unstack("role", fill_value=0)
    roles = roles.reindex(columns=list(ROLES), fill_value=0).rename(columns={"source": "manual_sources"})
    covered = coverage.merge(frames[["frame_id", "modality", "altitude_m"]], on="frame_id")
    share = covered.groupby(["modality", "altitude_m"]).labelled_fraction.mean().rename("pseudo_labelled_share")
    table = pd.concat([counts, roles, share], axis=1).fillna({"manual_sources": 0, "held_out": 0}).reset_index()
    table[["manual_sources", "held_out"]] = table[["manual_sources", "held_out"]].astype(int)
    if len(held_out):
        scored = held_out.assign(altitude_m=held_out.altitude.str.rstrip("m"))
        scored = scored[scored.altitude_m != "combined"].astype({"altitude_m": int})
        table = table.merge(
            scored[["modality", "altitude_m", "accuracy", "fwmiou"]].rename(
                columns={"accuracy": "held_out_accuracy", "fwmiou": "held_out_fwmiou"}
            ),
            how="left",
        )
    table.insert(0, "scene", scene)
    return table
