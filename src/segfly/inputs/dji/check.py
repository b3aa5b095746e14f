"""``segfly check DIR``: a drone folder read before a long build, in seconds (headers only, nothing written into it).

What it says: the cameras and where each one's focal comes from; RTK or not; the altitude levels; the flight
lines, each frame's forward overlap with the next and side overlap with the nearest frame of another line
(ground footprints from the altitude above take-off and the field of view, the camera looking down); gaps
along the lines; the images that cannot be used and why; and a verdict on whether segfly's defaults should
do. A flight-plan picture shows the camera centres and footprints.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from segfly.base.io import atomic_output, markdown_table
from segfly.inputs.dji.cameras import load_table
from segfly.inputs.dji.ingest import IngestSettings, posed_frames, usable_photos
from segfly.inputs.dji.metadata import MetadataError, pose_accuracy

# Below these the defaults may not do: stereo mapping's classic floor is 60 % forward; Brighton's 64 / 62 %
# reconstructs on the defaults, the demo flies 80 / 70 %.
MIN_FORWARD, MIN_SIDE = 0.6, 0.5
LINE_TURN_DEG = 45.0  # a change of heading this large starts a new flight line
GAP_SHARE = 0.5  # a step with less than this share of the line's median forward overlap is a gap
MIN_FRAMES = 10  # fewer frames of a modality make too small a block to reconstruct reliably


@dataclass
class FlightCheck:
    """What ``segfly check`` found; :meth:`text` is what it prints."""

    folder: Path
    cameras: pd.DataFrame
    levels: pd.DataFrame  # per modality and altitude level: frames, lines, overlaps
    gaps: list[str]
    skipped: pd.DataFrame
    pose_source: str
    problems: list[str] = field(default_factory=list)  # why the defaults may not do
    rows: list[dict] = field(default_factory=list, repr=False)  # the frames as the ingest would pose them
    camera_of: dict = field(default_factory=dict, repr=False)  # camera id -> Camera

    @property
    def verdict(self) -> str:
        if not self.problems:
            return "the defaults should do"
        return "the defaults may not do: " + "; ".join(self.problems)

    def text(self) -> str:
        parts = [
            f"# {self.folder}\n",
            f"Poses: {self.pose_source}.\n",
            "## Cameras\n",
            markdown_table(self.cameras),
            "\n## Altitude levels (overlaps: median, ground footprints of a nadir camera)\n",
            markdown_table(self.levels, floatfmt="{:.2f}"),
            f"\n## Gaps along the lines ({len(self.gaps)})\n",
            "".join(f"- {g}\n" for g in self.gaps) or "none\n",
            f"\n## Images that cannot be used ({len(self.skipped)})\n",
            markdown_table(self.skipped) if len(self.skipped) else "none\n",
            f"\nVerdict: {self.verdict}.\n",
        ]
        return "\n".join(parts)


def _footprint(camera, height_m: float) -> tuple[float, float]:
    """Ground width and height (m) of a nadir frame ``height_m`` above the ground."""
    return height_m * camera.width / camera.fx, height_m * camera.height / camera.fy


def overlap(a, b, camera, height_m: float) -> float:
    """Share of frame ``a``'s ground footprint that frame ``b``'s covers (both nadir, ``a``'s image axes)."""
    width, height = _footprint(camera, height_m)
    dx, dy, _ = a["pose"].R @ (b["pose"].center - a["pose"].center)
    return float(max(0.0, 1 - abs(dx) / width) * max(0.0, 1 - abs(dy) / height))


def flight_lines(rows: list[dict]) -> list[list[dict]]:
    """The rows (one modality and level, in time order) cut where the heading turns by LINE_TURN_DEG or more."""
    lines, heading = [[rows[0]]] if rows else [], None
    for prev, row in zip(rows, rows[1:]):
        step = row["pose"].center[:2] - prev["pose"].center[:2]
        new = np.degrees(np.arctan2(step[1], step[0])) if np.hypot(*step) > 1e-6 else heading
        if heading is not None and new is not None and abs((new - heading + 180) % 360 - 180) >= LINE_TURN_DEG:
            lines.append([])
        lines[-1].append(row)
        heading = new
    return lines


def _level(rows: list[dict], camera, height_m: float) -> tuple[dict, list[str]]:
    lines = flight_lines(sorted(rows, key=lambda r: r["timestamp_s"]))
    forward = [[overlap(a, b, camera, height_m) for a, b in zip(line, line[1:])] for line in lines]
    gaps = [
        f"{a['frame_id']} -> {b['frame_id']}: {100 * o:.0f} % forward overlap "
        f"(the line's median {100 * np.median(f):.0f} %)"
        for line, f in zip(lines, forward)
        for (a, b), o in zip(zip(line, line[1:]), f)
        if len(f) >= 3 and o < GAP_SHARE * np.median(f)
    ]
    side = []
    for k, line in enumerate(lines):
        others = [r for j, other in enumerate(lines) if j != k for r in other]
        side += [max(overlap(a, b, camera, height_m) for b in others) for a in line] if others else []
    steps = [o for f in forward for o in f]
    figures = {
        "frames": len(rows),
        "lines": len(lines),
        "forward_overlap": float(np.median(steps)) if steps else float("nan"),
        "side_overlap": float(np.median(side)) if side else float("nan"),
    }
    return figures, gaps


def check_folder(folder: str | Path, settings: IngestSettings | None = None) -> FlightCheck:
    """Read a DJI folder's headers and judge its flight (module docstring); nothing is written."""
    folder, settings = Path(folder), settings or IngestSettings()
    table = load_table(settings.cameras)
    if not folder.is_dir():
        raise MetadataError(folder, "not a folder of DJI images")
    metas, skipped = usable_photos(folder)
    skipped = pd.DataFrame(skipped, columns=["file", "problem"])
    if not metas:
        raise MetadataError(folder, f"no usable DJI image ({len(skipped)} unusable)")
    _, cameras, focals, rows = posed_frames(metas, settings, table)
    accuracy = pose_accuracy(metas)
    source = "RTK fixed" if accuracy["source"] == "rtk" else "GNSS without RTK"
    levels, gaps, problems = [], [], []
    for modality, altitude in sorted({(r["modality"], r["altitude_m"]) for r in rows}):
        members = [r for r in rows if r["modality"] == modality and r["altitude_m"] == altitude]
        figures, found = _level(members, cameras[members[0]["camera_id"]], float(altitude))
        levels.append({"modality": modality, "altitude_m": int(altitude), **figures})
        gaps += [f"{modality} {altitude} m: {g}" for g in found]
        where = f"{modality} at {altitude} m"
        if figures["forward_overlap"] < MIN_FORWARD:
            problems.append(
                f"{where} flies {100 * figures['forward_overlap']:.0f} % forward overlap (< {100 * MIN_FORWARD:.0f} %)"
            )
        if figures["side_overlap"] < MIN_SIDE:
            problems.append(
                f"{where} flies {100 * figures['side_overlap']:.0f} % side overlap (< {100 * MIN_SIDE:.0f} %)"
            )
        if figures["lines"] < 2:
            problems.append(f"{where} is a single flight line: no side overlap to tie the block across")
    for modality in sorted({r["modality"] for r in rows}):
        n = sum(r["modality"] == modality for r in rows)
        if n < MIN_FRAMES:
            problems.append(f"only {n} {modality} frames (a block of {MIN_FRAMES} or more reconstructs reliably)")
    if gaps:
        problems.append(f"{len(gaps)} gap(s) along the lines")
    camera_table = pd.DataFrame(
        [
            {
                "camera_id": cid,
                "frames": sum(r["camera_id"] == cid for r in rows),
                "fx": round(cam.fx, 1),
                "focal_from": focals[cid].source,
            }
            for cid, cam in cameras.items()
        ]
    )
    return FlightCheck(folder, camera_table, pd.DataFrame(levels), gaps, skipped, source, problems, rows, cameras)


def plot_flight(check: FlightCheck, path: str | Path) -> None:
    """The camera centres and ground footprints of every level, one panel per modality, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    modalities = sorted({r["modality"] for r in check.rows})
    centres = np.array([r["pose"].center[:2] for r in check.rows])
    extent = np.ptp(centres, axis=0) + 1.0
    aspect = float(np.clip(extent[1] / extent[0], 0.35, 1.5))  # the panels shaped like the flight
    fig, axes = plt.subplots(1, len(modalities), figsize=(6 * len(modalities), 1.5 + 6 * aspect), squeeze=False)
    for ax, modality in zip(axes[0], modalities):
        for row in (r for r in check.rows if r["modality"] == modality):
            camera = check.camera_of[row["camera_id"]]
            width, height = _footprint(camera, float(row["altitude_m"]))
            corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * [width / 2, height / 2]
            rotation = row["pose"].R.T[:2, :2]  # image axes on the ground
            ground = row["pose"].center[:2] + corners @ rotation.T
            ax.plot(ground[:, 0], ground[:, 1], lw=0.4, alpha=0.5, color="tab:blue")
        centres = np.array([r["pose"].center for r in check.rows if r["modality"] == modality])
        ax.plot(centres[:, 0], centres[:, 1], ".-", color="tab:red", lw=0.6, ms=3)
        ax.set_aspect("equal")
        ax.set_title(f"{modality}: {len(centres)} frames (centres and footprints)")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
    fig.suptitle(f"{'/'.join(check.folder.resolve().parts[-2:])}: {check.verdict}", fontsize=9, wrap=True)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=100, bbox_inches="tight")
    plt.close(fig)
