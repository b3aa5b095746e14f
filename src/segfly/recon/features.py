"""SIFT features of a survey's images, written into a COLMAP database for COLMAP's matcher and mapper.

OpenCV's SIFT (Lowe's detector, from the image doubled first, as COLMAP's ``first_octave: -1``) instead
of COLMAP's CPU extractor: faster, and as many features as asked where COLMAP keeps more (the matching's
cost grows with their square; docs/decisions/0004-sfm-features.md). What COLMAP does around the detector is
kept:

- images larger than MAX_IMAGE_SIZE are downscaled first, and their keypoints scaled back;
- keypoints in COLMAP's pixel convention (the image's corner at (0, 0): ``x_colmap = x_segfly + 0.5``),
  with the affine shape COLMAP's ``FeatureKeypoint(x, y, scale, orientation)`` builds (OpenCV's angle);
- descriptors L1-root normalised to uint8 (COLMAP's default ``Normalization.L1_ROOT``);
- contrast threshold in COLMAP's units (``peak_threshold`` on the difference of Gaussians of a [0, 1]
  image, per scale: OpenCV's ``contrastThreshold`` is three times it with three scales an octave).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import cv2
import numpy as np
import pycolmap

from segfly.base.camera import Camera
from segfly.base.parallel import map_frames
from segfly.base.progress import Progress

log = logging.getLogger(__name__)

EXTRACTOR = "opencv-sift, largest scales, 3"  # in the database's key: a change here rebuilds the databases
MAX_IMAGE_SIZE = 3200  # COLMAP's default (FeatureExtractionOptions.eff_max_image_size for SIFT)
_SCALES_PER_OCTAVE = 3  # COLMAP's octave_resolution, OpenCV's nOctaveLayers
_EDGE_THRESHOLD = 10.0  # both libraries' default
# The half-size image's features are kept when they are this share of those asked: the image doubled costs SIFT
# four times the pyramid for the last third (docs/decisions/0010-sift-largest-scales-sized-by-image-no-cross-check.md).
HALF_SIZE_SHARE = 2 / 3


def grey_image(path: str | Path) -> np.ndarray:
    """The image as 8-bit grey; a 16-bit (radiometric thermal) one stretched over its own range."""
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH)
    if image is None:
        raise ValueError(f"{path}: cannot be read as an image")
    if image.dtype != np.uint8:
        lo, hi = float(image.min()), float(image.max())
        image = np.round((image - lo) * (255.0 / max(hi - lo, 1e-12))).astype(np.uint8)
    return image


def sift_scale(width: int, height: int) -> float:
    """The factor SIFT sees an image of this size at: downscaled to MAX_IMAGE_SIZE when larger."""
    return min(1.0, MAX_IMAGE_SIZE / max(width, height))


def sift(image: np.ndarray, max_features: int, peak_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints ((N, 6) float32: x, y in COLMAP's convention in the pixels of ``image`` as given, and the
    affine shape a11, a12, a21, a22) and descriptors ((N, 128) uint8, L1-root) of at most ``max_features``
    SIFT features, the largest scales first as COLMAP keeps them: the strongest responses instead are mostly
    the finest scales, which repeat poorly across views (docs/decisions/0004-sfm-features.md).

    The largest scales do not need the image doubled: where the image at half size (doubled by SIFT back to
    the image's own size) holds HALF_SIZE_SHARE of ``max_features`` or more, they are taken from it (up to
    ``max_features``), and SIFT's pyramid costs a quarter. The demo's 1000x750 frames hold 3,200-6,300 there
    at 30 m for 3,000 asked (the same largest scales as from the image doubled) and 2,050-3,200 at 40 and
    50 m, Brighton's 20,000 for 8,192; flat thermal frames hold 600-1,600 and are detected from the image
    doubled (COLMAP's ``first_octave: -1``;
    docs/decisions/0010-sift-largest-scales-sized-by-image-no-cross-check.md)."""
    h, w = image.shape
    scale = sift_scale(w, h)
    small = (
        image if scale == 1.0 else cv2.resize(image, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA)
    )
    detector = cv2.SIFT_create(
        nOctaveLayers=_SCALES_PER_OCTAVE,
        contrastThreshold=_SCALES_PER_OCTAVE * peak_threshold,
        edgeThreshold=_EDGE_THRESHOLD,
        enable_precise_upscale=True,  # pixel x of the image doubled is 2x: without, keypoints shift by 0.25 px
    )
    half = cv2.resize(small, (small.shape[1] // 2, small.shape[0] // 2), interpolation=cv2.INTER_AREA)
    seen, found = half, detector.detect(half, None)
    if len(found) < HALF_SIZE_SHARE * max_features:
        seen, found = small, detector.detect(small, None)
    if not found:
        return np.zeros((0, 6), np.float32), np.zeros((0, 128), np.uint8)
    keep = np.argsort([-k.size for k in found], kind="stable")[:max_features]
    found, descriptors = detector.compute(seen, [found[k] for k in keep])
    factor = np.array([w / seen.shape[1], h / seen.shape[0]])
    xy = (np.array([k.pt for k in found]) + 0.5) * factor  # corner-origin coordinates scale with the image
    sigma = np.array([k.size for k in found]) / 2 * factor.mean()  # OpenCV's size is twice the blob's scale
    angle = np.deg2rad([k.angle for k in found])
    cos, sin = sigma * np.cos(angle), sigma * np.sin(angle)
    keypoints = np.column_stack([xy, cos, -sin, sin, cos]).astype(np.float32)
    return keypoints, l1_root_uint8(descriptors)


def l1_root_uint8(descriptors: np.ndarray) -> np.ndarray:
    """COLMAP's L1_ROOT normalisation and its uint8 storage: each descriptor divided by its L1 norm, square
    rooted (unit L2 length: Euclidean distances then compare as the Hellinger kernel), x512, clamped to 255."""
    l1 = descriptors / np.maximum(descriptors.sum(axis=1, keepdims=True), 1e-12)
    return np.minimum(np.round(512.0 * np.sqrt(l1)), 255).astype(np.uint8)


def write_features(
    db_path: Path, root: Path, names: list[str], camera: Camera, max_features: int, peak_threshold: float, threads: int
) -> None:
    """Import ``names`` (paths under ``root``) as one camera's images into the database at ``db_path`` and
    write each one's SIFT features. Images already holding features are skipped: an interrupted run resumes
    after its last written image."""
    model, params = camera.to_colmap_params()
    reader = pycolmap.ImageReaderOptions(camera_model=model, camera_params=",".join(f"{p:.12g}" for p in params))
    db = pycolmap.Database.open(db_path)
    try:
        cameras, imported = db.read_all_cameras(), {image.name for image in db.read_all_images()}
    finally:
        db.close()
    if cameras:  # a resumed run: its images join the camera already there
        reader.existing_camera_id = cameras[0].camera_id
    new = [name for name in names if name not in imported]
    if new:
        pycolmap.import_images(db_path, root, pycolmap.CameraMode.SINGLE, new, reader)
    db = pycolmap.Database.open(db_path)
    try:
        ids = {image.name: image.image_id for image in db.read_all_images()}
        todo = [name for name in names if not db.exists_keypoints(ids[name])]
        log.info(
            "SIFT features of %d images (%d already in the database; %d threads)",
            len(todo),
            len(names) - len(todo),
            threads,
        )
        progress = Progress("SIFT features", len(todo), log)
        work = lambda name: sift(grey_image(os.path.join(root, name)), max_features, peak_threshold)  # noqa: E731
        for name, (keypoints, descriptors) in zip(todo, map_frames(work, todo, threads)):
            db.write_descriptors(
                ids[name], pycolmap.FeatureDescriptors(pycolmap.FeatureExtractorType.SIFT, descriptors)
            )
            db.write_keypoints(ids[name], keypoints)  # last: an image holding keypoints holds its descriptors
            progress.step()
    finally:
        db.close()
