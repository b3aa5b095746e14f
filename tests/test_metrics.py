"""Metrics on hand-computed cases."""

import numpy as np
import pytest

from segfly.metrics import confusion, scores


def test_hand_computed_case():
    truth = np.array([1, 1, 2, 2, 0, 3])
    prediction = np.array([1, 2, 2, 2, 5, 0])  # pixel 4 is unlabeled in truth: ignored
    s = scores(confusion(truth, prediction, [1, 2, 3]), [1, 2, 3])
    assert s.pixels == 5
    assert s.accuracy == pytest.approx(3 / 5)
    assert s.iou == pytest.approx({1: 1 / 2, 2: 2 / 3, 3: 0.0})
    assert s.frequency == pytest.approx({1: 0.4, 2: 0.4, 3: 0.2})
    assert s.fwmiou == pytest.approx(0.4 * 0.5 + 0.4 * 2 / 3)


def test_perfect_prediction_and_absent_class():
    truth = np.array([[1, 1], [9, 9]], np.uint8)
    s = scores(confusion(truth, truth, [1, 9, 14]), [1, 9, 14])
    assert s.accuracy == 1.0 and s.fwmiou == 1.0
    assert np.isnan(s.iou[14])  # neither in truth nor predicted


def test_brute_force_agreement():
    rng = np.random.default_rng(0)
    ids = [1, 2, 6, 16]
    truth = rng.choice([0, 1, 2, 6, 16], size=5000)
    prediction = rng.choice([0, 1, 2, 6, 16, 33], size=5000)
    s = scores(confusion(truth, prediction, ids), ids)
    evaluated = truth != 0
    assert s.accuracy == pytest.approx(np.mean(prediction[evaluated] == truth[evaluated]))
    for c in ids:
        tp = np.sum((truth == c) & (prediction == c))
        fp = np.sum((truth != c) & evaluated & (prediction == c))
        fn = np.sum((truth == c) & (prediction != c))
        assert s.iou[c] == pytest.approx(tp / (tp + fp + fn))


def test_size_mismatch_is_an_error():
    with pytest.raises(ValueError, match="differ in size"):
        confusion(np.zeros(3), np.zeros(4), [1])
