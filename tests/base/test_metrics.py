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


def _brute_edges(labels, ignore=0):
    h, w = labels.shape
    edge = np.zeros((h, w), bool)
    for i in range(h):
        for j in range(w):
            for di, dj in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                a, b = i + di, j + dj
                if 0 <= a < h and 0 <= b < w and labels[i, j] != ignore and labels[a, b] != ignore:
                    edge[i, j] |= labels[i, j] != labels[a, b]
    return edge


def _brute_distance(mask):
    pts = np.argwhere(mask)
    grid = np.argwhere(np.ones(mask.shape, bool))
    if not len(pts):
        return np.full(mask.shape, np.inf)
    d = np.sqrt(((grid[:, None, :] - pts[None, :, :]) ** 2).sum(-1)).min(axis=1)
    return d.reshape(mask.shape)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_edge_counts_match_a_brute_force_count(seed):
    """Edges, their matches within 1 and 3 px and the accuracy by distance to the nearest true edge, against loops
    over every pixel pair (random blocky maps with unlabelled holes)."""
    from segfly.base.metrics import EDGE_DISTANCE_BINS_PX, EDGE_TOLERANCES_PX, class_edges, edge_counts

    rng = np.random.default_rng(seed)
    truth = np.kron(rng.integers(0, 4, (6, 8)), np.ones((4, 4), np.int64)).astype(np.uint8)
    prediction = truth.copy()
    prediction[rng.random(truth.shape) < 0.1] = rng.integers(1, 4)
    prediction = np.roll(prediction, 1, axis=1)  # edges a pixel off
    true_edge, pred_edge = _brute_edges(truth), _brute_edges(prediction) & (truth != 0)
    assert np.array_equal(class_edges(truth), true_edge)
    to_true, to_pred = _brute_distance(true_edge), _brute_distance(pred_edge)
    counts = edge_counts(truth, prediction)
    for k, d in enumerate(EDGE_TOLERANCES_PX):
        expected = [
            (pred_edge & (to_true <= d + 1e-6)).sum(),
            pred_edge.sum(),
            (true_edge & (to_pred <= d + 1e-6)).sum(),
        ]
        assert counts["boundary"][k].tolist() == [*expected, true_edge.sum()]
    labelled = truth != 0
    edges = np.r_[-np.inf, EDGE_DISTANCE_BINS_PX, np.inf]
    for b in range(len(EDGE_DISTANCE_BINS_PX) + 1):
        inside = labelled & (to_true > edges[b]) & (to_true <= edges[b + 1])
        assert counts["distance"][b].tolist() == [int((inside & (truth == prediction)).sum()), int(inside.sum())]


def test_boundary_f_is_one_for_a_perfect_map_and_drops_when_edges_move():
    from segfly.base.metrics import boundary_f, edge_counts

    truth = np.zeros((20, 20), np.uint8) + 1
    truth[:, 10:] = 2
    assert boundary_f(edge_counts(truth, truth)["boundary"]).tolist() == [1.0, 1.0]
    moved = np.roll(truth, 2, axis=1)  # the edge 2 px off (and a new one where the roll wraps)
    f1, f3 = boundary_f(edge_counts(truth, moved)["boundary"])
    assert f1 < 0.6 and f3 > f1
    assert np.isnan(boundary_f(edge_counts(np.ones((5, 5), np.uint8), np.ones((5, 5), np.uint8))["boundary"])).all()
