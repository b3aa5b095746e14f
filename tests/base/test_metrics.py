"""Metrics on hand-computed cases."""

import numpy as np
import pytest

from segfly.base.metrics import confusion, scores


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


@pytest.mark.parametrize("ignore_id", [0, 6])
def test_label_maps_count_as_a_pixel_loop_counts(ignore_id):
    """uint8 label maps take a one-pass count (metrics._id_pairs): the matrix a loop over the pixels builds, with
    ids outside the classes, unlabeled predictions and an ignored id that is one of the classes."""
    rng = np.random.default_rng(1)
    ids = [1, 2, 6, 16]
    truth = rng.choice([0, 1, 2, 6, 16, 40], size=(60, 80)).astype(np.uint8)
    prediction = rng.choice([0, 1, 2, 6, 16, 33, 255], size=(60, 80)).astype(np.uint8)
    expected = np.zeros((len(ids) + 1, len(ids)), np.int64)
    for t, p in zip(truth.ravel(), prediction.ravel()):
        if t in ids and t != ignore_id:
            expected[ids.index(p) if p in ids else len(ids), ids.index(t)] += 1
    got = confusion(truth, prediction, ids, ignore_id)
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(got, confusion(truth.astype(np.int64), prediction, ids, ignore_id))  # general path
