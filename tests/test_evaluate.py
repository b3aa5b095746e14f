"""Evaluation pictures: the manual-vs-pseudo disagreement map on a hand-made case."""

import numpy as np

from segfly.transfer_scores import disagreement


def test_disagreement_marks_agreement_green_conflict_red_and_unlabeled_black():
    manual = np.array([[1, 2, 0], [3, 3, 4]], np.uint8)
    pseudo = np.array([[1, 5, 2], [0, 3, 9]], np.uint8)
    out = disagreement(manual, pseudo)
    green, red, black = (40, 170, 60), (220, 30, 30), (0, 0, 0)
    expected = [[green, red, black], [black, green, red]]
    assert out.shape == (2, 3, 3) and out.dtype == np.uint8
    assert (out == np.array(expected, np.uint8)).all()
