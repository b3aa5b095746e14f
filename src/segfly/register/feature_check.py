"""The registration measured without truth: checkpoints matched between each ``RGB_aligned`` image and its thermal
frame, the residual offset of the registration at each, in thermal pixels (how cross-spectral registration
results on real RGB-T pairs are published: the share of checkpoints within 1, 3 and 5 px).

- Both images are compared by their edges, not their intensities: the gradient magnitude of the smoothed grey
  image, which a hot and a dark object share whatever the sign of their contrast in either band.
- Checkpoints are thermal corners (the structure tensor's smaller eigenvalue over the template), the strongest per
  grid cell, so they spread over the frame and an edge's slide along itself cannot pass for a match.
- Each is matched by normalised cross-correlation of its thermal template over a search window of the
  ``RGB_aligned`` edges, the peak refined to a fraction of a pixel; a match is kept when its correlation is high and
  matching back from the RGB side returns to the checkpoint (a cross-check): the residual is then the offset.
- Checkpoints whose window the ``RGB_aligned`` image leaves black (outside the RGB frame, occluded) are not tried.
  An unmatched checkpoint says nothing about the registration, so the shares are over the matched ones and the
  matched share stands beside them.

How well this reads the true residual on synthetic scenes, and the choice of its settings:
docs/decisions/0038-registration-on-matched-features.md.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from segfly.base.io import read_image, write_image, write_parquet, write_table
from segfly.base.metrics import within_shares
from segfly.base.progress import Progress
from segfly.inputs.preview import panel, sample_frames

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FeatureCheckSettings:
    sigma_px: float = 1.0  # Gaussian smoothing before the gradient (thermal pixels)
    template_px: int = 41  # the matched square's side
    search_px: int = 12  # largest offset looked for, each way: a peak on the window's edge counts as beyond
    cell_px: int = 48  # one checkpoint per cell of this side at most
    min_corner: float = 0.05  # a checkpoint's corner strength, of the frame's strongest
    min_ncc: float = 0.5  # the correlation a match needs
    cross_check_px: float = 1.0  # matching back from the RGB side returns within this
    min_valid: float = 0.98  # share of the search window the RGB_aligned image covers (non-black)

    @classmethod
    def from_dict(cls, d: dict | None) -> FeatureCheckSettings:
        return cls(**(d or {}))


def edges(image: np.ndarray, sigma_px: float) -> np.ndarray:
    """float32 gradient magnitude of the smoothed grey image."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    smooth = cv2.GaussianBlur(grey.astype(np.float32), (0, 0), sigma_px)
    return cv2.magnitude(cv2.Sobel(smooth, cv2.CV_32F, 1, 0), cv2.Sobel(smooth, cv2.CV_32F, 0, 1))


def covered(aligned: np.ndarray) -> np.ndarray:
    """Where the RGB_aligned image has content (a warp leaves what it cannot sample black)."""
    return (aligned.reshape(*aligned.shape[:2], -1) != 0).any(axis=-1)


def checkpoints(thermal: np.ndarray, s: FeatureCheckSettings) -> np.ndarray:
    """(N, 2) integer (x, y): the strongest corner of each cell whose template and search window fit the frame."""
    strength = cv2.cornerMinEigenVal(edges(thermal, s.sigma_px), s.template_px | 1)
    reach = s.template_px // 2 + s.search_px
    h, w = strength.shape
    inner = np.zeros_like(strength, dtype=bool)
    inner[reach : h - reach, reach : w - reach] = True
    strength = np.where(inner, strength, 0)
    floor = s.min_corner * float(strength.max()) if strength.max() > 0 else np.inf
    found = []
    for y0 in range(0, h, s.cell_px):
        for x0 in range(0, w, s.cell_px):
            cell = strength[y0 : y0 + s.cell_px, x0 : x0 + s.cell_px]
            i, j = np.unravel_index(np.argmax(cell), cell.shape)
            if cell[i, j] >= floor:
                found.append((x0 + j, y0 + i))
    return np.array(found, np.int64).reshape(-1, 2)


def _subpixel(response: np.ndarray, i: int, j: int) -> tuple[float, float]:
    """The parabola's vertex through the peak and its neighbours, per axis (0 at the window's edge)."""

    def vertex(a, b, c):
        d = a - 2 * b + c
        return 0.5 * (a - c) / d if d < 0 else 0.0

    di = vertex(*response[i - 1 : i + 2, j]) if 0 < i < response.shape[0] - 1 else 0.0
    dj = vertex(*response[i, j - 1 : j + 2]) if 0 < j < response.shape[1] - 1 else 0.0
    return dj, di


def match_offset(source: np.ndarray, target: np.ndarray, x: int, y: int, s: FeatureCheckSettings):
    """(dx, dy, ncc, on_edge): where the template of ``source`` at (x, y) lies in ``target``, searched within
    ``search_px``; ``on_edge`` when the peak is on the window's edge (the offset may be larger)."""
    half, r = s.template_px // 2, s.search_px
    template = source[y - half : y + half + 1, x - half : x + half + 1]
    window = target[y - half - r : y + half + r + 1, x - half - r : x + half + r + 1]
    response = cv2.matchTemplate(window, template, cv2.TM_CCOEFF_NORMED)
    i, j = np.unravel_index(np.argmax(response), response.shape)
    dj, di = _subpixel(response, i, j)
    on_edge = i in (0, 2 * r) or j in (0, 2 * r)
    return j - r + dj, i - r + di, float(response[i, j]), bool(on_edge)


CHECKPOINT_COLUMNS = ["x", "y", "dx", "dy", "ncc", "matched", "error_px"]


def frame_checkpoints(thermal: np.ndarray, aligned: np.ndarray, s: FeatureCheckSettings) -> pd.DataFrame:
    """Per checkpoint of one thermal frame: x, y, the offset (dx, dy) of its match in RGB_aligned, ncc, matched
    and error_px (the offset's length; inf for a peak on the search window's edge)."""
    thermal_edges, aligned_edges = edges(thermal, s.sigma_px), edges(aligned, s.sigma_px)
    valid = covered(aligned).astype(np.float32)
    side = s.template_px + 2 * s.search_px
    coverage = cv2.boxFilter(valid, -1, (side, side), normalize=True, borderType=cv2.BORDER_CONSTANT)
    rows = []
    for x, y in checkpoints(thermal, s):
        if coverage[y, x] < s.min_valid:
            continue
        dx, dy, ncc, on_edge = match_offset(thermal_edges, aligned_edges, x, y, s)
        back = _cross_check(aligned_edges, thermal_edges, x, y, dx, dy, s)
        matched = ncc >= s.min_ncc and back
        error = np.inf if on_edge else float(np.hypot(dx, dy))
        rows.append(dict(x=int(x), y=int(y), dx=dx, dy=dy, ncc=ncc, matched=bool(matched), error_px=error))
    return pd.DataFrame(rows, columns=CHECKPOINT_COLUMNS)


def _cross_check(aligned_edges, thermal_edges, x, y, dx, dy, s: FeatureCheckSettings) -> bool:
    """Matching the RGB side's template at the match back into the thermal edges returns to (x, y)."""
    xr, yr = int(round(x + dx)), int(round(y + dy))
    reach = s.template_px // 2 + s.search_px
    h, w = thermal_edges.shape[:2]
    if not (reach <= xr < w - reach and reach <= yr < h - reach):
        return False
    bx, by, _, _ = match_offset(aligned_edges, thermal_edges, xr, yr, s)
    return bool(np.hypot(xr + bx - x, yr + by - y) <= s.cross_check_px)


def scene_checkpoints(thermal: pd.DataFrame, aligned_dir_of, s: FeatureCheckSettings) -> pd.DataFrame:
    """Every thermal frame's checkpoints (frame_id and altitude_m beside), ``aligned_dir_of(altitude_m)`` the folder
    of that altitude's RGB_aligned images; frames without one (no RGB twin) are left out, counted in the log."""
    tables, missing = [], 0
    progress = Progress(f"checkpoints of {len(thermal)} thermal frames", len(thermal), log)
    for row in thermal.itertuples(index=False):
        path = Path(aligned_dir_of(row.altitude_m)) / f"{row.frame_id}.png"
        if path.exists():
            table = frame_checkpoints(read_image(row.image_path), read_image(path), s)
            tables.append(table.assign(frame_id=row.frame_id, altitude_m=row.altitude_m))
        else:
            missing += 1
        progress.step()
    if missing:
        log.warning(
            "%d of %d thermal frames without an RGB_aligned image (no twin): not checked", missing, len(thermal)
        )
    columns = ["frame_id", "altitude_m", *CHECKPOINT_COLUMNS]
    return pd.concat(tables, ignore_index=True)[columns] if tables else pd.DataFrame(columns=columns)


def within_table(points: pd.DataFrame) -> pd.DataFrame:
    """Per altitude and combined: the frames with a checkpoint, the checkpoints tried, the matched ones and their
    share, and of the matched ones the share within 1, 3 and 5 px and the median residual."""
    rows = []
    for label, group in [*[(f"{a}m", g) for a, g in points.groupby("altitude_m")], ("combined", points)]:
        shares = within_shares(group.error_px[group.matched.astype(bool)].to_numpy(np.float64))
        matched = shares.pop("checkpoints")
        tried = len(group)
        rows.append(
            dict(
                altitude=label,
                frames=group.frame_id.nunique(),
                checkpoints=tried,
                matched=matched,
                matched_share=matched / tried if tried else np.nan,
                **shares,
            )
        )
    return pd.DataFrame(rows)


# RGB colours of a matched checkpoint by its residual (<= 1, 3, 5 px, beyond) and of an unmatched one
RESIDUAL_COLOURS = ((0, 200, 0), (255, 220, 0), (255, 128, 0), (230, 0, 0))
UNMATCHED_COLOUR = (150, 150, 150)
ARROW_GAIN = 5  # offsets drawn this many times their length, so a 1 px residual shows


def check_image(thermal: np.ndarray, aligned: np.ndarray, points: pd.DataFrame) -> np.ndarray:
    """The thermal frame beside its RGB_aligned image, each checkpoint drawn on both: a dot coloured by its residual
    (green <= 1, yellow <= 3, orange <= 5 px, red beyond; grey unmatched) and its offset, magnified, as an arrow."""
    grey = thermal if thermal.ndim == 2 else cv2.cvtColor(thermal, cv2.COLOR_RGB2GRAY)
    tiles = [np.repeat(grey[..., None], 3, axis=2), aligned.copy()]
    for p in points.itertuples(index=False):
        if p.matched:
            colour = RESIDUAL_COLOURS[int(np.searchsorted([1, 3, 5], p.error_px))]
        else:
            colour = UNMATCHED_COLOUR
        start = (int(p.x), int(p.y))
        for tile in tiles:
            if p.matched and np.isfinite(p.error_px):
                end = (int(round(p.x + ARROW_GAIN * p.dx)), int(round(p.y + ARROW_GAIN * p.dy)))
                cv2.arrowedLine(tile, start, end, colour, 1, cv2.LINE_AA, tipLength=0.2)
            cv2.circle(tile, start, 3, colour, -1, cv2.LINE_AA)
    return panel([tiles], height=grey.shape[0])


def write_feature_check(
    thermal: pd.DataFrame, aligned_dir_of, out_dir: str | Path, s: FeatureCheckSettings, check_frames: int = 2
) -> pd.DataFrame:
    """``checkpoints.parquet``, ``within_px.{parquet,md}`` (with ``scene`` first) and ``checks/<frame_id>.png`` for
    ``check_frames`` frames per altitude."""
    out_dir, scene = Path(out_dir), thermal.scene.iloc[0]
    points = scene_checkpoints(thermal, aligned_dir_of, s)
    write_parquet(out_dir / "checkpoints.parquet", points)
    table = within_table(points)
    write_table(out_dir / "within_px", table.assign(scene=scene)[["scene", *table.columns]])
    for row in sample_frames(thermal, check_frames).itertuples(index=False):
        path = Path(aligned_dir_of(row.altitude_m)) / f"{row.frame_id}.png"
        if path.exists():
            mine = points[points.frame_id == row.frame_id]
            image = check_image(read_image(row.image_path), read_image(path), mine)
            write_image(out_dir / "checks" / f"{row.frame_id}.png", image)
    log.info("registration on matched features, %s:\n%s", scene, table.to_string(index=False))
    return table


def gather_within(folders) -> pd.DataFrame:
    """Every scene's ``within_px.parquet`` (of ``folders``) in one table; its columns only where no scene
    registered."""
    tables = [pd.read_parquet(Path(f) / "within_px.parquet") for f in folders]
    if tables:
        return pd.concat(tables, ignore_index=True)
    no_points = pd.DataFrame(columns=["frame_id", "altitude_m", *CHECKPOINT_COLUMNS])
    return pd.DataFrame(columns=["scene", *within_table(no_points).columns])
