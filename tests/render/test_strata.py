"""Pixel strata of a rendered frame and the accuracy reweighted over them (segfly.render.confidence.strata)."""

import numpy as np
import pandas as pd
import pytest

from segfly.render.confidence.evidence import PixelEvidence
from segfly.render.confidence.model import ConfidenceModel, confidence_map
from segfly.render.confidence.selfcheck import strata_weights
from segfly.render.confidence.strata import SOURCE_PX_BINS, STRATA, strata_rows, stratified_accuracy, stratum_counts


def _evidence(rng, h, w, step):
    stage = rng.integers(0, 5, (h, w)).astype(np.uint8)
    bh, bw = -(-h // step), -(-w // step)
    source_px = rng.choice(np.r_[0.0, SOURCE_PX_BINS, 100.0, rng.uniform(0, 80, 20)], (bh, bw)).astype(np.float32)
    return PixelEvidence(stage, source_px, source_px, source_px, np.zeros((bh, bw), np.int32), step)


@pytest.mark.parametrize("step", [1, 2])
def test_stratum_counts_equal_binning_every_labelled_pixel(step):
    rng = np.random.default_rng(step)
    ev = _evidence(rng, 9, 13, step)
    mask = rng.random((9, 13)) < 0.6
    # Brute force: each pixel's block distance, binned by the edges (a distance on an edge falls above it).
    d = np.repeat(np.repeat(ev.source_px, step, 0), step, 1)[:9, :13]
    b = np.searchsorted(SOURCE_PX_BINS, d, side="right")
    stratum = (ev.stage.astype(int) - 1) * (len(SOURCE_PX_BINS) + 1) + b
    for where in (None, mask):
        keep = (ev.stage > 0) & (True if where is None else where)
        expected = np.bincount(stratum[keep], minlength=STRATA)
        np.testing.assert_array_equal(stratum_counts(ev, where), expected)
    # The render rule counts them in the confidence map's pass: the same counts, the same map.
    model = ConfidenceModel({"stage": {"weights": [0, 3, 2, 1, 0]}}, 0.0, {"score": [0, 1], "confidence": [0, 1]})
    counts = np.zeros(STRATA, np.int64)
    fused = confidence_map(model, ev, None, strata=counts)
    np.testing.assert_array_equal(counts, np.bincount(stratum[ev.stage > 0], minlength=STRATA))
    np.testing.assert_array_equal(fused, confidence_map(model, ev, None))


def test_strata_rows_keep_the_non_empty_strata():
    counts = np.zeros(STRATA, np.int64)
    counts[[0, 7]] = [5, 2]
    assert strata_rows("f", counts) == [
        {"frame_id": "f", "stratum": 0, "pixels": 5},
        {"frame_id": "f", "stratum": 7, "pixels": 2},
    ]


def test_stratified_accuracy_weighs_each_stratum_by_the_population():
    # Sample: stratum 0 all right (90 px), stratum 1 half right (10 px); population: half and half.
    right, pixels = np.array([90, 5, 0]), np.array([90, 10, 0])
    assert stratified_accuracy(right, pixels, [1, 1, 0]) == pytest.approx(0.75)
    # A stratum the sample lacks takes the pooled accuracy (95 %).
    assert stratified_accuracy(right, pixels, [1, 0, 1]) == pytest.approx((1 + 0.95) / 2)
    assert np.isnan(stratified_accuracy(right, pixels, [0, 0, 0]))


def test_strata_weights_sum_the_frames_asked_for(tmp_path):
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    pd.DataFrame({"frame_id": ["x", "y"], "stratum": [0, 3], "pixels": [4, 6]}).to_parquet(a)
    pd.DataFrame({"frame_id": ["z"], "stratum": [3], "pixels": [5]}).to_parquet(b)
    weights = strata_weights([a, b], ["x", "z"])
    assert weights.shape == (STRATA,) and (weights[0], weights[3], weights.sum()) == (4, 5, 9)
    assert strata_weights([a, tmp_path / "missing.parquet"], ["x"]) is None
