"""Evaluation of pseudo labels against held-out ground truth, as the paper measures them (section 5.3,
supplement): label transfer per altitude and modality (Table 3), the rendering ablation in the
source views (Table 4), the quality-efficiency trade-off of fewer annotated frames (RGB and thermal
rows), the resolution study (every RGB frame at a quarter of its pixels), and the class frequency
discrepancy between manual and pseudo labels. All over the SegFly classes, 0 ignored.

Reads ``truth/`` of a synthetic survey (evaluation is one of the two stages allowed to).
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from segfly.base.io import read_image, write_html_tables, write_image, write_table
from segfly.base.metrics import EDGE_DISTANCE_BINS_PX, EDGE_TOLERANCES_PX, boundary_f, confusion, edge_counts, scores
from segfly.base.progress import Progress
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.tiles import PointTiles
from segfly.inputs.preview import panel
from segfly.labels.lift import LabelledView, LiftSettings, denoise_neighbours, lift
from segfly.render.semantic import RenderSettings, render_labels
from segfly.synth import truth

log = logging.getLogger(__name__)


@dataclasses.dataclass
class SceneData:
    """Everything evaluation reads for one scene."""

    survey: Path
    frames: pd.DataFrame
    sources: list[LabelledView]  # the manual label of every annotated frame
    source_ids: list[str]
    points: np.ndarray
    labels: np.ndarray  # lifted class per point
    poses: dict  # the pipeline's poses (refined RGB, recorded thermal)
    cameras: dict
    rendered_dir: Path  # results/<scene>/labels: <modality>/<alt>m/<frame_id>.png
    taxonomy: Taxonomy
    render: dict  # modality -> RenderSettings (the modalities the scene has)
    lift: LiftSettings
    prior: list[int]
    seen: list | None = None  # per source, the points it votes for (segfly.labels.lift.voting_views; None: z-buffer)

    @functools.cached_property
    def tiles(self) -> PointTiles:
        """One frustum index over the cloud, shared by every render of the evaluation."""
        return PointTiles(self.points)

    @functools.cached_property
    def denoise_nn(self) -> np.ndarray | None:
        """The denoising pass's neighbours over the cloud, shared by every lift of the evaluation."""
        return denoise_neighbours(self.points, self.lift.denoise_k) if self.lift.denoise_k > 1 else None


def _score_row(matrix, ids, **keys) -> dict:
    s = scores(matrix, ids)
    labelled = matrix[:-1].sum() / matrix.sum() if matrix.sum() else np.nan  # the truth's pixels given a label
    return {**keys, "accuracy": s.accuracy, "fwmiou": s.fwmiou, "pixels": s.pixels, "labelled_share": float(labelled)}


def _source_counts(raw: np.ndarray, pseudo: np.ndarray, merged_to: np.ndarray) -> np.ndarray:
    """(256, 2): per source class id of the truth, its pixels given their SegFly class, and its pixels."""
    raw = raw.ravel()
    right = pseudo.ravel() == merged_to[raw]
    return np.stack([np.bincount(raw, right, 256), np.bincount(raw, minlength=256)], axis=1).astype(np.int64)


def _source_recall_rows(counts: np.ndarray, merged_to: np.ndarray, taxonomy: Taxonomy, keys: dict) -> list[dict]:
    """Per source class in the truth that the SegFly taxonomy keeps: the share of its pixels labelled with its SegFly
    class. A merged class's IoU hides which of its sources fail (a cable tower is a ground obstacle)."""
    rows = []
    for c in np.flatnonzero(counts[:, 1]):
        if merged_to[c] == 0:
            continue  # ignored (unlabeled) in SegFly: not scored
        rows.append(
            {
                **keys,
                "source_class": taxonomy.name_of(int(c)),
                "segfly_class": taxonomy.name_of(int(merged_to[c])),
                "pixels": int(counts[c, 1]),
                "recall": float(counts[c, 0] / counts[c, 1]),
            }
        )
    return rows


def _per_altitude(frames: pd.DataFrame, frame_confusion, ids, **keys) -> list[dict]:
    """Score rows per altitude and one 'combined' row, summing each frame's confusion matrix."""
    rows, total = [], 0
    for alt, group in frames.groupby("altitude_m"):
        m = sum(frame_confusion(row) for row in group.itertuples(index=False))
        rows.append(_score_row(m, ids, **keys, altitude=f"{alt}m", frames=len(group)))
        total = total + m
    rows.append(_score_row(total, ids, **keys, altitude="combined", frames=len(frames)))
    return rows


def transfer(d: SceneData) -> dict[str, pd.DataFrame]:
    """The pipeline's pseudo labels of every non-source frame against the truth, per modality and altitude:
    ``transfer`` (accuracy, FWmIoU, the boundary F-score at each of EDGE_TOLERANCES_PX), ``class_iou`` (each
    class's IoU and truth share), ``edge_distance`` (accuracy by distance to the nearest true class edge) and
    ``source_class_recall`` (each source class's share labelled with its SegFly class)."""
    ids = d.taxonomy.segfly_ids
    targets = d.frames[~d.frames.frame_id.isin(d.source_ids)]
    n_rgb = int((d.frames.modality == "rgb").sum())
    tables = {"transfer": [], "class_iou": [], "edge_distance": [], "source_class_recall": []}
    bins = [f"<= {b} px" for b in EDGE_DISTANCE_BINS_PX] + [f"> {EDGE_DISTANCE_BINS_PX[-1]} px"]
    merged_to = d.taxonomy.to_segfly(np.arange(256, dtype=np.uint8))  # each source id's SegFly class
    for modality, group in targets.groupby("modality"):
        per_altitude = {}
        for row in group.itertuples(index=False):
            path = d.rendered_dir / row.modality / f"{row.altitude_m}m" / f"{row.frame_id}.png"
            raw = truth.read_label(d.survey, row.frame_id)
            true, pseudo = d.taxonomy.to_segfly(raw), d.taxonomy.to_segfly(read_image(path, True))
            edges = edge_counts(true, pseudo)
            m, boundary, distance, sources = per_altitude.get(row.altitude_m, (0, 0, 0, 0))
            per_altitude[row.altitude_m] = (
                m + confusion(true, pseudo, ids),
                boundary + edges["boundary"],
                distance + edges["distance"],
                sources + _source_counts(raw, pseudo, merged_to),
            )
        levels = [(f"{a}m", [a], int((group.altitude_m == a).sum())) for a in sorted(per_altitude)]
        for altitude, keys, frames in [*levels, ("combined", sorted(per_altitude), len(group))]:
            m, boundary, distance, sources = (sum(per_altitude[a][i] for a in keys) for i in range(4))
            keys_ = dict(modality=modality, altitude=altitude)
            tables["source_class_recall"] += _source_recall_rows(sources, merged_to, d.taxonomy, keys_)
            row = _score_row(m, ids, **keys_, frames=frames)
            row.update({f"boundary_f{tol}px": float(f) for tol, f in zip(EDGE_TOLERANCES_PX, boundary_f(boundary))})
            tables["transfer"].append(row)
            s = scores(m, ids)
            tables["class_iou"] += [
                {**keys_, "class": d.taxonomy.name_of(c), "iou": s.iou[c], "truth_share": s.frequency[c]} for c in ids
            ]
            tables["edge_distance"] += [
                {**keys_, "distance": name, "pixels": int(n), "accuracy": float(r / n) if n else np.nan}
                for name, (r, n) in zip(bins, distance)
            ]
        tables["transfer"][-1]["manual_share"] = len(d.source_ids) / n_rgb if modality == "rgb" else 0.0
    return {name: pd.DataFrame(rows) for name, rows in tables.items()}


def _render_confusion(
    d: SceneData, row, pose, labels: np.ndarray, settings: RenderSettings, truth_labels, scale: float = 1.0
):
    """Rendered vs true labels of one frame; at ``scale`` != 1 both at that multiple of the frame's size
    (the truth resized by nearest neighbour, the render settings rescaled as for such frames)."""
    camera = d.cameras[row.camera_id]
    if scale != 1:
        settings = settings.rescaled(row.modality, camera.width, scale)
        camera = camera.scaled(scale)
        truth_labels = cv2.resize(truth_labels, (camera.width, camera.height), interpolation=cv2.INTER_NEAREST)
    rendered, _ = render_labels(d.points, labels, pose, camera, settings, d.tiles)
    ids = d.taxonomy.segfly_ids
    return confusion(d.taxonomy.to_segfly(truth_labels), d.taxonomy.to_segfly(rendered), ids)


def render_and_score(
    d: SceneData, frames: pd.DataFrame, poses: dict, labels: np.ndarray, what: str, scale: float = 1.0
) -> np.ndarray:
    """Render ``labels`` into ``frames`` at ``poses``; the summed confusion matrix against truth."""
    m = 0
    progress = Progress(what, len(frames), log)
    for row in frames.itertuples(index=False):
        m = m + _render_confusion(
            d, row, poses[row.frame_id], labels, d.render[row.modality], truth.read_label(d.survey, row.frame_id), scale
        )
        progress.step()
    return m


def thermal_true_poses(d: SceneData) -> pd.DataFrame:
    """Thermal labels rendered with the true poses: what registration can reach (vs recorded poses)."""
    ids = d.taxonomy.segfly_ids
    thermal = d.frames[d.frames.modality == "thermal"]
    if thermal.empty:
        return pd.DataFrame()
    true = truth.true_poses(d.survey)
    progress = Progress("thermal, true poses", len(thermal), log)

    def frame_confusion(row):
        progress.step()
        return _render_confusion(
            d, row, true[row.frame_id], d.labels, d.render["thermal"], truth.read_label(d.survey, row.frame_id)
        )

    return pd.DataFrame(_per_altitude(thermal, frame_confusion, ids, poses="true"))


ABLATION = {
    "A (no occlusion filtering)": dict(occlusion=False),
    "B (no splatting)": dict(splat=False),
    "C (no depth-guided distribution)": dict(fill=False),
    "D (all stages)": {},
}


def ablation(d: SceneData, scales=(1,), n_frames: int | None = None) -> pd.DataFrame:
    """Render into the source views (``n_frames`` of them, spread over the list; None: all) and
    compare with their manual labels (the paper's Table 4).

    At ``scale`` s > 1 the source cameras have s times the pixels (the manual labels resized by
    nearest neighbour): the paper's 5472 px frames see the cloud sparser than their pixels, which
    is where occlusion filtering and splatting matter; at the demo's 1000 px they barely do.
    """
    ids = d.taxonomy.segfly_ids
    views = [d.sources[i] for i in _spread(len(d.sources), n_frames or len(d.sources))]
    rows = []
    for scale in scales:
        progress = Progress(f"ablation at {scale}x", len(ABLATION) * len(views), log)
        for name, change in ABLATION.items():
            m = 0
            for pose, camera, manual in views:
                view = camera.scaled(scale) if scale != 1 else camera
                settings = dataclasses.replace(d.render["rgb"].rescaled("rgb", camera.width, scale), **change)
                rendered, _ = render_labels(d.points, d.labels, pose, view, settings, d.tiles)
                reference = cv2.resize(manual, (view.width, view.height), interpolation=cv2.INTER_NEAREST)
                m = m + confusion(d.taxonomy.to_segfly(reference), d.taxonomy.to_segfly(rendered), ids)
                progress.step()
            rows.append(_score_row(m, ids, scale=scale, width=view.width, variant=name, frames=len(views)))
    return pd.DataFrame(rows)


def tradeoff(d: SceneData, fractions=(1 / 3, 2 / 3, 1.0), n_frames: int = 20) -> pd.DataFrame:
    """Fewer annotated frames: lift from a subset of the sources, render into ``n_frames`` targets of each
    modality (the paper's RGB and thermal rows; the thermal frames' manual share is 0, as there)."""
    ids = d.taxonomy.segfly_ids
    targets = d.frames[~d.frames.frame_id.isin(d.source_ids)]
    samples = {modality: _sample(group, n_frames) for modality, group in targets.groupby("modality")}
    n_rgb = int((d.frames.modality == "rgb").sum())
    rows = []
    for fraction in fractions:
        k = max(1, round(fraction * len(d.sources)))
        keep = _spread(len(d.sources), k)
        labels = (
            d.labels
            if k == len(d.sources)
            else lift(
                d.points,
                [d.sources[i] for i in keep],
                d.taxonomy.ids[1:],
                d.prior,
                d.lift,
                None if d.seen is None else [d.seen[i] for i in keep],
                d.denoise_nn,
            )[0]
        )
        for modality, sample in samples.items():
            m = render_and_score(d, sample, d.poses, labels, f"trade-off {len(keep)} sources, {modality}")
            rows.append(
                _score_row(
                    m,
                    ids,
                    sources=len(keep),
                    modality=modality,
                    frames=len(sample),
                    manual_share=len(keep) / n_rgb if modality == "rgb" else 0.0,
                )
            )
    return pd.DataFrame(rows)


def scaled_view(view: LabelledView, factor: float) -> LabelledView:
    """A labelled view as it would be with its image resized by ``factor`` (the label by nearest neighbour)."""
    camera = view.camera.scaled(factor)
    labels = cv2.resize(view.labels, (camera.width, camera.height), interpolation=cv2.INTER_NEAREST)
    return LabelledView(view.pose, camera, labels)


def resolution(d: SceneData, n_frames: int = 20, factor: float = 0.5) -> pd.DataFrame:
    """The supplement's resolution study: the label transfer with every RGB frame at ``factor`` of its width
    and height (0.5: a quarter of the pixels), beside full resolution, on ``n_frames`` RGB targets.

    At the reduced resolution the manual labels are resized and lifted through the resized cameras, and
    the targets rendered and scored at that size. The cloud stays the full-resolution reconstruction
    (the paper reconstructs from the reduced frames too; a second reconstruction per scene is not run)."""
    ids = d.taxonomy.segfly_ids
    targets = d.frames[(d.frames.modality == "rgb") & ~d.frames.frame_id.isin(d.source_ids)]
    sample = _sample(targets, n_frames)
    reduced_sources = [scaled_view(v, factor) for v in d.sources]
    reduced = lift(d.points, reduced_sources, d.taxonomy.ids[1:], d.prior, d.lift, d.seen, d.denoise_nn)[0]
    rows = []
    for name, labels, scale in (("full", d.labels, 1.0), ("quarter", reduced, factor)):
        m = render_and_score(d, sample, d.poses, labels, f"resolution: {name}", scale)
        camera = d.cameras[sample.camera_id.iloc[0]].scaled(scale)
        rows.append(_score_row(m, ids, resolution=name, width=camera.width, height=camera.height, frames=len(sample)))
    return pd.DataFrame(rows)


def _spread(n_items: int, k: int) -> np.ndarray:
    """Indices of ``k`` of ``n_items`` items, evenly spread (all of them when k >= n_items)."""
    return np.unique(np.linspace(0, n_items - 1, min(k, n_items)).round().astype(int))


def _sample(frames: pd.DataFrame, n: int) -> pd.DataFrame:
    return frames.iloc[_spread(len(frames), n)]


def with_geometry(d: SceneData, points: np.ndarray, poses: dict, cameras: dict) -> SceneData:
    """``d`` on another geometry: the same manual labels lifted onto ``points`` seen from ``poses`` (by z-buffer)."""
    camera_of = dict(zip(d.frames.frame_id, d.frames.camera_id))
    sources = [LabelledView(poses[f], cameras[camera_of[f]], view.labels) for f, view in zip(d.source_ids, d.sources)]
    labels = lift(points, sources, d.taxonomy.ids[1:], d.prior, d.lift)[0]
    return dataclasses.replace(
        d, points=points, labels=labels, poses=poses, cameras=cameras, sources=sources, seen=None
    )


def geometry_comparison(
    d: SceneData, other: SceneData, n_per_altitude: int = 10, names=("reconstruction", "oracle")
) -> pd.DataFrame:
    """RGB label transfer of the same target frames with the pipeline's geometry and with ``other``."""
    ids = d.taxonomy.segfly_ids
    targets = d.frames[(d.frames.modality == "rgb") & ~d.frames.frame_id.isin(d.source_ids)]
    sample = pd.concat([_sample(g, n_per_altitude) for _, g in targets.groupby("altitude_m")])
    rows = []
    for name, data in zip(names, (d, other)):
        progress = Progress(f"{name} geometry", len(sample), log)

        def frame_confusion(row, data=data, progress=progress):
            progress.step()
            return _render_confusion(
                data,
                row,
                data.poses[row.frame_id],
                data.labels,
                data.render["rgb"],
                truth.read_label(data.survey, row.frame_id),
            )

        rows += _per_altitude(sample, frame_confusion, ids, geometry=name)
    table = pd.DataFrame(rows)
    first = table[table.geometry == names[0]].set_index("altitude").accuracy
    table["accuracy_minus_" + names[1]] = table.altitude.map(
        first - table[table.geometry == names[1]].set_index("altitude").accuracy
    )
    return table


def class_frequency(d: SceneData) -> pd.DataFrame:
    """Per-class pixel shares (%) in the manual labels and in the RGB pseudo labels, and their difference."""
    ids = d.taxonomy.segfly_ids
    manual = np.zeros(256)
    for _, _, labels in d.sources:
        manual += np.bincount(d.taxonomy.to_segfly(labels).ravel(), minlength=256)
    pseudo = np.zeros(256)
    for path in sorted((d.rendered_dir / "rgb").glob("*m/*.png")):
        pseudo += np.bincount(d.taxonomy.to_segfly(read_image(path, True)).ravel(), minlength=256)
    manual_pct = 100 * manual[ids] / max(manual[ids].sum(), 1)
    pseudo_pct = 100 * pseudo[ids] / max(pseudo[ids].sum(), 1)
    table = pd.DataFrame(
        {
            "class": [d.taxonomy.name_of(i) for i in ids],
            "manual_pct": manual_pct,
            "pseudo_pct": pseudo_pct,
            "abs_diff_pct": np.abs(manual_pct - pseudo_pct),
        }
    )
    mean = {"class": "mean", "manual_pct": np.nan, "pseudo_pct": np.nan, "abs_diff_pct": table.abs_diff_pct.mean()}
    return pd.concat([table, pd.DataFrame([mean])], ignore_index=True)


def disagreement(manual: np.ndarray, pseudo: np.ndarray, unlabeled: int = 0) -> np.ndarray:
    """Green where the two agree, red where both are labelled and differ, black where either is unlabeled."""
    out = np.zeros(manual.shape + (3,), np.uint8)
    both = (manual != unlabeled) & (pseudo != unlabeled)
    out[both & (manual == pseudo)] = (40, 170, 60)
    out[both & (manual != pseudo)] = (220, 30, 30)
    return out


def manual_vs_pseudo_panel(d: SceneData, path: Path, n: int = 3) -> None:
    """One row per source frame (up to ``n``, spread over the list): image, manual label, the pseudo
    label rendered into that view, and where they disagree."""
    by_id = d.frames.set_index("frame_id")
    picks = [
        d.source_ids[i] for i in np.linspace(0, len(d.source_ids) - 1, min(n, len(d.source_ids))).round().astype(int)
    ]
    rows = []
    for frame_id, (_, _, manual) in zip(d.source_ids, d.sources):
        if frame_id not in picks:
            continue
        row = by_id.loc[frame_id]
        pseudo = read_image(d.rendered_dir / row.modality / f"{row.altitude_m}m" / f"{frame_id}.png", True)
        manual_s, pseudo_s = d.taxonomy.to_segfly(manual), d.taxonomy.to_segfly(pseudo)
        rows.append(
            [
                read_image(row.image_path),
                d.taxonomy.colorize(manual),
                d.taxonomy.colorize(pseudo),
                disagreement(manual_s, pseudo_s),
            ]
        )
    if rows:
        write_image(path, panel(rows))


def evaluate_scene(
    d: SceneData,
    out_dir: str | Path,
    truth_point_labels: np.ndarray | None = None,
    tradeoff_fractions=(1 / 3, 2 / 3, 1.0),
    tradeoff_frames: int = 20,
    oracle: SceneData | None = None,
    ablation_scales=(1,),
    ablation_frames: int | None = None,
) -> dict[str, pd.DataFrame]:
    """Every table of the scene; ``oracle`` (see :func:`with_geometry`) adds the geometry comparison."""
    out_dir = Path(out_dir)
    scene = d.frames.scene.iloc[0]
    tables = {
        **transfer(d),
        "thermal_true_poses": thermal_true_poses(d),
        "ablation": ablation(d, ablation_scales, ablation_frames),
        "tradeoff": tradeoff(d, tradeoff_fractions, tradeoff_frames),
        "resolution": resolution(d, tradeoff_frames),
        "class_frequency": class_frequency(d),
    }
    if oracle is not None:
        tables["geometry_comparison"] = geometry_comparison(d, oracle, max(1, tradeoff_frames // 2))
    if truth_point_labels is not None:
        tables["lifting"] = pd.DataFrame(
            [
                {
                    "points": len(d.labels),
                    "agreement_with_true_point_labels": float(np.mean(d.labels == truth_point_labels)),
                }
            ]
        )
    for name, table in tables.items():
        if not table.empty:
            write_table(out_dir / name, table.assign(scene=scene)[["scene", *table.columns]])
    write_html_tables(out_dir / "tables.html", f"{scene}: evaluation", tables)
    manual_vs_pseudo_panel(d, out_dir / "manual_vs_pseudo.jpg")
    return tables
