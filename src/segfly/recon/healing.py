"""Gates that heal what they can: when a stage misses its quality gate (segfly.recon.gates) and the setting to
try is one segfly can change itself, the stage runs once more with it, and the better attempt stands. Every
attempt's figures go into the stage's report; the gate names what was tried when the second fails too.

- SfM whose reprojection error, triangulated share or pose residual misses: the focal freed where it was
  fixed (a lens off its EXIF value by a few percent, a consumer drone's in-camera crop); frames that did not
  register: twice the features and half the SIFT contrast threshold.
- A dense cloud that covers too little: the stereo at full size where it ran at a lower scale, else two more
  stereo partners per frame and one view fewer for a voxel.
"""

from __future__ import annotations

import dataclasses

from segfly.recon.gates import GateSettings, failures
from segfly.recon.mvs_settings import MvsSettings

MAX_FEATURES = 16384  # the most features a retry asks for (matching grows with their square)
SPARSE_FIGURES = ("mean_reprojection_error_px", "triangulated_share", "pose_residual_m")


def missed(figures: dict, gates: GateSettings, keys) -> bool:
    """Whether ``figures`` miss a gate of ``keys``."""
    return bool(failures({k: v for k, v in figures.items() if k in keys}, gates))


def sparse_remedy(settings, figures: dict, gates: GateSettings, features: int):
    """(SfM settings to try, what changed) for a sparse model whose ``figures`` miss their gates, or None when
    segfly has nothing to change. ``features``: those the attempt asked for."""
    changes, said = {}, []
    if missed(figures, gates, SPARSE_FIGURES) and not settings.refine_focal:
        changes["refine_focal"] = True
        said.append("the focal freed")
    if missed(figures, gates, ("registered_share",)) and features < MAX_FEATURES:
        changes.update(max_features=min(2 * features, MAX_FEATURES), peak_threshold=settings.peak_threshold / 2)
        said.append(f"{changes['max_features']} features at SIFT threshold {changes['peak_threshold']:g}")
    return (dataclasses.replace(settings, **changes), ", ".join(said)) if changes else None


def dense_remedy(settings: MvsSettings):
    """(MVS settings to try, what changed) for a dense cloud that covers too little, or None."""
    if settings.scale < 1:
        return dataclasses.replace(settings, scale=1.0), f"the stereo at full size (scale 1, was {settings.scale:g})"
    return (
        dataclasses.replace(
            settings, stereo_neighbours=settings.stereo_neighbours + 2, min_views=max(1, settings.min_views - 1)
        ),
        f"{settings.stereo_neighbours + 2} stereo partners a frame and {max(1, settings.min_views - 1)} views a voxel",
    )


def better(a: dict, b: dict, gates: GateSettings) -> dict:
    """Of two attempts' figures, the one missing fewer gates (then the lower reprojection error, the larger
    coverage); ``a`` on a tie."""

    def rank(figures):
        return (
            len(failures(figures, gates)),
            figures.get("mean_reprojection_error_px") or 0.0,
            -(figures.get("cloud_coverage") or 0.0),
        )

    return b if rank(b) < rank(a) else a
