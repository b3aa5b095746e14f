"""The registration measured on matched features: offsets read against hand-made shifts, the correlation against a
brute-force loop, and the tables a scene's check writes."""

import cv2
import numpy as np
import pandas as pd
import pytest

from segfly.register import feature_check as fc

SHIFT = (2.3, -1.4)  # the thermal content lies this far (x, y) off in the aligned image


def scene_image(seed=0, size=(256, 320)) -> np.ndarray:
    """An RGB image of blobs and boxes (edges and corners) over a fine texture the thermal frame lacks."""
    rng = np.random.default_rng(seed)
    image = np.full((*size, 3), 90, np.uint8)
    for _ in range(40):
        colour = tuple(int(c) for c in rng.integers(0, 255, 3))
        x, y = int(rng.integers(0, size[1])), int(rng.integers(0, size[0]))
        if rng.random() < 0.5:
            cv2.circle(image, (x, y), int(rng.integers(5, 20)), colour, -1)
        else:
            cv2.rectangle(image, (x, y), (x + int(rng.integers(8, 40)), y + int(rng.integers(8, 40))), colour, -1)
    texture = rng.normal(0, 6, image.shape)
    return np.clip(image + texture, 0, 255).astype(np.uint8)


def thermal_of(rgb: np.ndarray, shift=SHIFT) -> np.ndarray:
    """Another band: inverted, non-linear contrast, no texture; content at p taken from the RGB image at p + shift."""
    grey = cv2.GaussianBlur(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), (0, 0), 1.5).astype(np.float64)
    band = 255 * (1 - grey / 255) ** 2
    move = np.float64([[1, 0, shift[0]], [0, 1, shift[1]]])
    moved = cv2.warpAffine(band, move, band.shape[::-1], flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    return np.clip(moved, 0, 255).astype(np.uint8)


def test_matched_checkpoints_read_a_known_shift_across_bands():
    rgb = scene_image()
    points = fc.frame_checkpoints(thermal_of(rgb), rgb, fc.FeatureCheckSettings())
    matched = points[points.matched]
    assert len(points) >= 20 and len(matched) >= 0.6 * len(points)
    assert np.median(np.abs(matched.dx - SHIFT[0])) < 0.15 and np.median(np.abs(matched.dy - SHIFT[1])) < 0.15
    assert np.allclose(matched.error_px, np.hypot(matched.dx, matched.dy))
    table = fc.within_table(matched.assign(frame_id="f", altitude_m=30)).set_index("altitude")
    assert table.loc["30m", "within_1px"] == 0 and table.loc["30m", "within_3px"] > 0.9  # |shift| = 2.69 px
    assert table.loc["combined", "matched"] == len(matched) and table.loc["combined", "matched_share"] == 1.0


def test_a_registered_pair_reads_near_zero_and_a_flat_or_uncovered_one_gives_no_checkpoint():
    rgb = scene_image(seed=1)
    points = fc.frame_checkpoints(thermal_of(rgb, (0.0, 0.0)), rgb, fc.FeatureCheckSettings())
    residual = points.error_px[points.matched]  # the bands' edge profiles differ: a fraction of a pixel
    assert np.median(residual) < 0.5 and (residual <= 1).mean() > 0.8
    flat = np.full((256, 320), 120, np.uint8)
    assert fc.frame_checkpoints(flat, rgb, fc.FeatureCheckSettings()).empty
    black = np.zeros_like(rgb)  # a warp that sampled nothing: no window is covered
    empty = fc.frame_checkpoints(thermal_of(rgb), black, fc.FeatureCheckSettings())
    assert empty.empty and list(empty.columns) == fc.CHECKPOINT_COLUMNS


def test_the_match_peak_is_the_brute_force_correlations_and_refined_by_the_parabola():
    s = fc.FeatureCheckSettings(template_px=15, search_px=4)
    rng = np.random.default_rng(3)
    source = cv2.GaussianBlur(rng.random((64, 64)).astype(np.float32), (0, 0), 1.0)
    target = np.roll(source, (2, -3), axis=(0, 1))  # content at p lies at p + (-3, 2) in target
    x = y = 32
    half, r = s.template_px // 2, s.search_px
    t = source[y - half : y + half + 1, x - half : x + half + 1]
    best, arg = -2.0, None
    for oy in range(-r, r + 1):  # normalised cross-correlation by hand
        for ox in range(-r, r + 1):
            w = target[y + oy - half : y + oy + half + 1, x + ox - half : x + ox + half + 1]
            a, b = t - t.mean(), w - w.mean()
            ncc = float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))
            if ncc > best:
                best, arg = ncc, (ox, oy)
    dx, dy, ncc, on_edge = fc.match_offset(source, target, x, y, s)
    assert arg == (-3, 2) and (round(dx), round(dy)) == arg and ncc == pytest.approx(best, abs=1e-4)
    assert not on_edge and abs(dx + 3) < 0.2 and abs(dy - 2) < 0.2
    peak = np.array([[0.2, 0.4, 0.2], [0.5, 1.0, 0.7], [0.2, 0.6, 0.2]])
    assert fc._subpixel(peak, 1, 1) == pytest.approx((0.5 * (0.5 - 0.7) / (0.5 - 2 + 0.7), 0.5 * (0.4 - 0.6) / -1.0))


def test_a_shift_beyond_the_search_window_is_missed_not_read_short():
    """Its peak lies on the window's edge: the residual is beyond the window (inf), not the window's reach."""
    rgb = scene_image(seed=2)
    points = fc.frame_checkpoints(thermal_of(rgb, (9.0, 0.0)), rgb, fc.FeatureCheckSettings(search_px=4))
    assert len(points) >= 20 and np.isinf(points.error_px).mean() > 0.8
    assert (points.error_px[points.matched] <= 1).sum() == 0


def test_a_scenes_check_writes_its_tables_and_images_and_the_gather_keeps_every_scene(tmp_path):
    from segfly.base.io import write_image

    frames, aligned = [], tmp_path / "aligned"
    for k, altitude in enumerate((30, 30, 50)):
        rgb = scene_image(seed=10 + k)
        if k < 2:  # the third has no RGB_aligned image (no twin)
            write_image(aligned / f"{altitude}m" / f"t{k}.png", rgb)
        image_path = str(tmp_path / f"thermal_{k}.png")
        write_image(image_path, thermal_of(rgb))
        frames.append(dict(scene="s", modality="thermal", frame_id=f"t{k}", altitude_m=altitude, image_path=image_path))
    out = tmp_path / "features"
    table = fc.write_feature_check(pd.DataFrame(frames), lambda a: aligned / f"{a}m", out, fc.FeatureCheckSettings(), 1)
    assert list(table.altitude) == ["30m", "combined"] and table.frames.tolist() == [2, 2]
    assert pd.read_parquet(out / "checkpoints.parquet").frame_id.unique().tolist() == ["t0", "t1"]
    assert sorted(p.name for p in (out / "checks").glob("*.png")) == ["t0.png"]
    check = cv2.imread(str(out / "checks" / "t0.png"))
    assert check.shape[0] >= 256 and check.shape[1] > 2 * 320  # thermal and RGB_aligned side by side
    gathered = fc.gather_within([out, out])
    assert len(gathered) == 4 and gathered.scene.unique().tolist() == ["s"]
    assert fc.gather_within([]).columns.tolist() == ["scene", *table.columns]
