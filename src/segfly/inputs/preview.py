"""Pictures people look at: colour previews of label maps, overlays on images, flight plans, panels.

Colour previews are derived outputs; the class-id PNGs stay the data.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from segfly.base.io import atomic_output, read_image, write_image  # noqa: E402
from segfly.base.taxonomy import Taxonomy  # noqa: E402
from segfly.inputs.labels_io import read_label_file  # noqa: E402


def overlay(image: np.ndarray, labels: np.ndarray, taxonomy: Taxonomy, alpha: float = 0.5) -> np.ndarray:
    """Label colours blended over an RGB (or grey) image; unlabeled pixels keep the image."""
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    colour = taxonomy.colorize(labels).astype(np.float32)
    out = image.astype(np.float32)
    mask = labels != taxonomy.unlabeled_id
    out[mask] = (1 - alpha) * out[mask] + alpha * colour[mask]
    return out.astype(np.uint8)


def depth_preview(depth: np.ndarray) -> np.ndarray:
    """Depth (0 = none) as a turbo colour map over its valid range."""
    valid = depth > 0
    if not valid.any():
        return np.zeros(depth.shape + (3,), np.uint8)
    lo, hi = np.percentile(depth[valid], [1, 99])
    scaled = np.clip((depth - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)
    rgb = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    rgb[~valid] = 0
    return rgb


def _fit(image: np.ndarray, height: int) -> np.ndarray:
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    width = round(image.shape[1] * height / image.shape[0])
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)


def panel(rows: list[list[np.ndarray]], height: int = 240, gap: int = 4) -> np.ndarray:
    """Tile images row by row at a common height, white gaps between."""
    lines = []
    for row in rows:
        tiles = [_fit(im, height) for im in row]
        parts = []
        for t in tiles:
            parts += [t, np.full((height, gap, 3), 255, np.uint8)]
        lines.append(np.concatenate(parts[:-1], axis=1))
    width = max(line.shape[1] for line in lines)
    padded = [np.pad(line, ((0, gap), (0, width - line.shape[1]), (0, 0)), constant_values=255) for line in lines]
    return np.concatenate(padded, axis=0)


def legend(taxonomy: Taxonomy, ids, path: Path) -> None:
    """A colour legend of the given class ids."""
    fig, ax = plt.subplots(figsize=(3.2, 0.3 * len(ids) + 0.4))
    for k, i in enumerate(ids):
        ax.add_patch(plt.Rectangle((0, k), 1, 0.8, color=np.asarray(taxonomy.color_lut[i]) / 255))
        ax.text(1.3, k + 0.4, f"{i:>2} {taxonomy.name_of(i)}", va="center", fontsize=9)
    ax.set_xlim(0, 6), ax.set_ylim(len(ids), -0.2), ax.axis("off")
    save_figure(fig, path)


def flight_plan(frames: pd.DataFrame, path: Path, title: str) -> None:
    """Camera centres per altitude and modality, seen from above."""
    fig, ax = plt.subplots(figsize=(7, 6))
    for (modality, alt), group in frames.groupby(["modality", "altitude_m"]):
        marker = "o" if modality == "rgb" else "x"
        ax.scatter(group.cx_w, group.cy_w, s=10, marker=marker, label=f"{modality} {alt} m ({len(group)})")
    manual = frames[frames.is_manual]
    if len(manual):
        ax.scatter(
            manual.cx_w, manual.cy_w, s=60, facecolors="none", edgecolors="k", label=f"manual labels ({len(manual)})"
        )
    ax.set_aspect("equal"), ax.set_xlabel("x east [m]"), ax.set_ylabel("y north [m]"), ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    save_figure(fig, path)


def label_previews(frames: pd.DataFrame, taxonomy: Taxonomy, out_dir: Path) -> int:
    """Colour preview and overlay of every manual label in ``frames``; returns how many."""
    manual = frames[frames.is_manual]
    for row in manual.itertuples(index=False):
        labels = read_label_file(row.label_path, taxonomy)
        write_image(out_dir / "labels" / f"{row.frame_id}.png", taxonomy.colorize(labels))
        write_image(out_dir / "overlays" / f"{row.frame_id}.jpg", overlay(read_image(row.image_path), labels, taxonomy))
    return len(manual)


def sample_frames(frames: pd.DataFrame, per_group: int) -> pd.DataFrame:
    """Evenly spaced frames per modality and altitude (deterministic)."""
    picks = []
    for _, group in frames.groupby(["modality", "altitude_m"]):
        idx = np.linspace(0, len(group) - 1, min(per_group, len(group))).round().astype(int)
        picks.append(group.iloc[np.unique(idx)])
    return pd.concat(picks, ignore_index=True) if picks else frames.iloc[:0]


def save_figure(fig, path: Path) -> None:
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)


def scene_previews(frames: pd.DataFrame, taxonomy: Taxonomy, out_dir: str | Path, per_altitude: int = 2) -> None:
    """A scene's pictures: flight plan, sample frames (RGB beside its thermal twin; thermal where none is RGB),
    manual labels."""
    out_dir = Path(out_dir)
    scene = frames.scene.iloc[0]
    flight_plan(frames, out_dir / "flight_plan.png", f"{scene}: camera centres (recorded poses)")
    by_id = frames.set_index("frame_id")
    rows, lead = [], "rgb" if (frames.modality == "rgb").any() else "thermal"  # a thermal-only flight's own
    for row in sample_frames(frames[frames.modality == lead], per_altitude).itertuples(index=False):
        tiles = [read_image(row.image_path)]
        if isinstance(row.pair_id, str) and row.pair_id in by_id.index:
            tiles.append(read_image(by_id.loc[row.pair_id, "image_path"]))
        rows.append(tiles)
    if rows:
        write_image(out_dir / "samples.jpg", panel(rows))
    n = label_previews(frames, taxonomy, out_dir)
    legend(taxonomy, [c.id for c in taxonomy.classes], out_dir / "legend.png")
    if n == 0:
        (out_dir / "labels").mkdir(parents=True, exist_ok=True)  # present and empty: no manual labels yet
