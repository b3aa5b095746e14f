"""SIFT features into COLMAP's database: COLMAP's conventions (pixel corner, downscaled images' keypoints
scaled back, L1-root descriptors), bad images named, and a rerun that resumes."""

import logging

import cv2
import numpy as np
import pycolmap
import pytest
from scipy.spatial import cKDTree

from segfly.base.camera import Camera
from segfly.recon import features


def blob_image(width, height, x, y, sigma=4.0):
    """A dark frame with one bright Gaussian blob centred on (x, y) in segfly's pixels (centres at integers)."""
    j, i = np.meshgrid(np.arange(width), np.arange(height))
    blob = np.exp(-((j - x) ** 2 + (i - y) ** 2) / (2 * sigma**2))
    return np.round(30 + 200 * blob).astype(np.uint8)


def strongest(image, **kw):
    keypoints, descriptors = features.sift(image, max_features=kw.get("max_features", 50), peak_threshold=0.0067)
    return keypoints, descriptors


def test_keypoints_are_in_colmaps_pixel_convention():
    keypoints, _ = strongest(blob_image(160, 120, 70.0, 50.0))
    nearest = keypoints[np.argmin(np.hypot(keypoints[:, 0] - 70.5, keypoints[:, 1] - 50.5))]
    np.testing.assert_allclose(nearest[:2], [70.5, 50.5], atol=0.05)  # COLMAP: corner at (0, 0)


def test_a_downscaled_images_keypoints_are_scaled_back(monkeypatch):
    monkeypatch.setattr(features, "MAX_IMAGE_SIZE", 160)  # COLMAP's 3200, made small
    keypoints, _ = strongest(blob_image(320, 240, 140.5, 100.5, sigma=8.0))
    nearest = keypoints[np.argmin(np.hypot(keypoints[:, 0] - 141.0, keypoints[:, 1] - 101.0))]
    np.testing.assert_allclose(nearest[:2], [141.0, 101.0], atol=0.15)  # in the full image's pixels
    assert np.hypot(*nearest[2:4]) > 4.0  # the blob's scale in full-size pixels, not the small image's


def _textured(seed=3):
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.integers(0, 255, (200, 260)).astype(np.uint8), (0, 0), 2.0)


def _scales(keypoints):
    return np.sort(np.hypot(keypoints[:, 2], keypoints[:, 4]))  # the affine shape's column: the scale


def test_the_largest_scales_are_kept_with_l1_root_descriptors():
    image = _textured()
    detector = cv2.SIFT_create(contrastThreshold=3 * 0.0067, enable_precise_upscale=True)
    every = sorted(k.size / 2 for k in detector.detect(image, None))  # from the image doubled
    at_half = detector.detect(cv2.resize(image, (130, 100), interpolation=cv2.INTER_AREA), None)
    assert len(every) > 750 and 400 < len(at_half) < 500
    # Under two thirds of those asked at half size: detected from the image doubled, exactly its largest scales.
    keypoints, descriptors = features.sift(image, max_features=750, peak_threshold=0.0067)
    assert len(keypoints) == len(descriptors) == 750 and descriptors.dtype == np.uint8
    np.testing.assert_allclose(_scales(keypoints), every[-750:], rtol=1e-6)
    # Two thirds or more: all the half-size image holds, fewer than asked.
    assert len(features.sift(image, max_features=600, peak_threshold=0.0067)[0]) == len(at_half)
    unclamped = descriptors.max(axis=1) < 255
    squares = ((descriptors[unclamped] / 512.0) ** 2).sum(axis=1)  # an L1-normalised vector, square rooted
    assert unclamped.sum() > 300 and np.all(np.abs(squares - 1) < 0.03)
    # Fewer: from the image at half size, the same largest scales to within its resampling, in full-size pixels.
    keypoints, descriptors = features.sift(image, max_features=200, peak_threshold=0.0067)
    assert len(keypoints) == len(descriptors) == 200
    assert np.median(np.abs(_scales(keypoints) / every[-200:] - 1)) < 0.03
    assert _scales(keypoints).min() > 0.95 * every[-200]
    doubled, _ = features.sift(image, max_features=750, peak_threshold=0.0067)
    offset, _ = cKDTree(doubled[:, :2]).query(keypoints[:, :2])
    assert np.median(offset) < 0.15  # the same pixel convention (a quarter-pixel slip reads 0.37)


def test_l1_root_by_hand():
    raw = np.zeros((2, 128), np.float32)
    raw[0, 0], raw[0, 1:33] = 96, 1  # L1 128: 0.75 and 32 x 1/128
    raw[1] = 2.0  # 128 x 1/128
    out = features.l1_root_uint8(raw)
    assert out[0, 0] == 255 and (out[0, 1:33] == 45).all() and (out[0, 33:] == 0).all()  # 443 clamped; 45.25
    assert (out[1] == 45).all()


def test_a_16_bit_image_is_stretched_and_a_bad_one_named(tmp_path):
    radiometric = 27000 + 40 * blob_image(64, 48, 30, 20).astype(np.uint16)  # a narrow band of 16 bits
    cv2.imwrite(str(tmp_path / "t.png"), radiometric)
    grey = features.grey_image(tmp_path / "t.png")
    assert grey.dtype == np.uint8 and grey.min() == 0 and grey.max() == 255
    (tmp_path / "bad.jpg").write_bytes(b"not a jpeg")
    with pytest.raises(ValueError, match="bad.jpg: cannot be read as an image"):
        features.grey_image(tmp_path / "bad.jpg")


def test_a_rerun_computes_only_the_images_without_features(tmp_path, monkeypatch, caplog):
    rng = np.random.default_rng(5)
    names = [f"f{k}.png" for k in range(3)]
    for name in names:
        cv2.imwrite(
            str(tmp_path / name), cv2.GaussianBlur(rng.integers(0, 255, (120, 160)).astype(np.uint8), (0, 0), 1.5)
        )
    camera = Camera(160, 120, 150.0, 150.0, 79.5, 59.5, (-0.1, 0.0, 0.0, 0.0, 0.0))
    db_path = tmp_path / "database.db"
    features.write_features(db_path, tmp_path, names[:2], camera, 300, 0.0067, threads=1)  # interrupted after two
    computed = []
    real_sift = features.sift
    monkeypatch.setattr(features, "sift", lambda image, *a: computed.append(image.shape) or real_sift(image, *a))
    with caplog.at_level(logging.INFO, logger="segfly.recon.features"):
        features.write_features(db_path, tmp_path, names, camera, 300, 0.0067, threads=1)
    assert computed == [(120, 160)] and "1 images (2 already in the database" in caplog.text
    db = pycolmap.Database.open(db_path)
    try:
        images = db.read_all_images()
        assert sorted(image.name for image in images) == names and db.num_cameras() == 1
        for image in images:
            keypoints = db.read_keypoints(image.image_id)
            assert 0 < len(keypoints) <= 300 and db.read_descriptors(image.image_id).data.shape == (len(keypoints), 128)
        params = db.read_all_cameras()[0].params
        np.testing.assert_allclose(params, camera.to_colmap_params()[1])  # the camera as the survey states it
    finally:
        db.close()


def test_features_per_image_follow_the_image_size_unless_set():
    from segfly.recon.sfm import SfmSettings, features_for

    def camera(w, h):
        return Camera(w, h, 0.8 * w, 0.8 * w, (w - 1) / 2, (h - 1) / 2)

    auto = SfmSettings()
    assert features_for(auto, camera(1000, 750)) == 2025  # 0.75 MP x 2700: the demo's RGB frames
    assert features_for(auto, camera(640, 512)) == 2000  # 885 by size, raised to the floor
    assert features_for(auto, camera(1600, 1200)) == 5184  # 1.92 MP x 2700
    assert features_for(auto, camera(4000, 2250)) == 8192  # SIFT sees 3200x1800 (5.76 MP): capped
    assert features_for(SfmSettings(max_features=500), camera(4000, 2250)) == 500
