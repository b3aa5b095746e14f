"""Lifting 2D labels to 3D: votes, prior tie-break, kNN completion, and bad labels."""

import numpy as np
import pandas as pd
import pytest
from support.views import CAM, down_at

from segfly.base.camera import project
from segfly.base.io import write_image, write_label
from segfly.geometry.cloud import Visibility
from segfly.labels.lift import (
    LabelledView,
    LiftSettings,
    class_prior,
    denoise_neighbours,
    knn_majority,
    lift,
    load_sources,
    prior_rank,
    seen_by_sources,
    vote,
    vote_decisions,
    voting_views,
)

IDS = np.array([1, 6, 16])


def ground(half=3.0, step=0.1):
    g = np.arange(-half, half + 1e-9, step)
    X, Y = np.meshgrid(g, g)
    return np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]


def split_labels():
    labels = np.full((60, 80), 6, np.uint8)
    labels[:, 40:] = 1  # image right = world +x for this camera
    return labels


def test_votes_follow_the_source_labels():
    points = ground()
    labels, stats = lift(points, [(down_at(0, 0), CAM, split_labels())], IDS, [6, 1, 16], LiftSettings(denoise_k=1))
    left, right = points[:, 0] < -0.2, points[:, 0] > 0.2
    assert (labels[left] == 6).all() and (labels[right] == 1).all()
    assert stats["voted"] == len(points)


def test_ties_go_to_the_prior():
    points = ground(1.0)
    a = (down_at(0, 0), CAM, np.full((60, 80), 6, np.uint8))
    b = (down_at(0, 0), CAM, np.full((60, 80), 1, np.uint8))
    labels, stats = lift(points, [a, b], IDS, [1, 6, 16], LiftSettings(denoise_k=1))
    assert (labels == 1).all() and stats["ties"] == len(points)
    labels, _ = lift(points, [a, b], IDS, [6, 1, 16], LiftSettings(denoise_k=1))
    assert (labels == 6).all()


def test_points_without_votes_take_their_neighbours_labels():
    seen = ground(3.0)
    unseen = np.array([[30.0, 0.0, 0.0], [-30.0, 0.0, 0.0]])  # outside the view
    points = np.concatenate([seen, unseen])
    labels, stats = lift(points, [(down_at(0, 0), CAM, split_labels())], IDS, [6, 1, 16], LiftSettings(denoise_k=1))
    assert stats["filled_by_knn"] == 2
    assert labels[-2] == 1 and labels[-1] == 6


def test_denoising_removes_an_isolated_mistake():
    points = ground(1.0)
    label_map = np.full((60, 80), 6, np.uint8)
    label_map[29, 39] = 16  # one wrong pixel at the image centre
    noisy, _ = lift(points, [(down_at(0, 0), CAM, label_map)], IDS, [6, 1, 16], LiftSettings(denoise_k=1))
    clean, _ = lift(points, [(down_at(0, 0), CAM, label_map)], IDS, [6, 1, 16], LiftSettings(denoise_k=8))
    assert (noisy == 16).any() and not (clean == 16).any()
    # The neighbours found once for the cloud (as the evaluation shares them between lifts) decide the same.
    nn = denoise_neighbours(points, 8)
    assert nn.shape == (len(points), 8) and (nn[:, 0] == np.arange(len(points))).all()  # each point first
    shared, _ = lift(points, [(down_at(0, 0), CAM, label_map)], IDS, [6, 1, 16], LiftSettings(denoise_k=8), None, nn)
    np.testing.assert_array_equal(shared, clean)


@pytest.mark.parametrize("n_classes", [1, 2, 7])
def test_vote_decisions_equal_numpys_argmax_and_sort(n_classes):
    rng = np.random.default_rng(n_classes)
    votes = rng.integers(0, 4, (5000, n_classes)).astype(np.uint16)  # many ties and unvoted rows
    votes[:50] = 0
    rank = prior_rank(np.arange(1, n_classes + 1), list(rng.permutation(np.arange(1, n_classes + 1))[:-1]))
    column, top, second = vote_decisions(votes, rank)
    np.testing.assert_array_equal(column, (votes + rank).argmax(axis=1))
    ordered = np.sort(votes, axis=1)
    np.testing.assert_array_equal(top, ordered[:, -1])
    np.testing.assert_array_equal(second, ordered[:, -2] if n_classes > 1 else 0)
    assert (top == second).any() and (top > second).any() if n_classes > 1 else (second == 0).all()


@pytest.mark.parametrize("weighted", [False, True])
def test_knn_majority_equals_a_count_per_row(weighted):
    rng = np.random.default_rng(3)
    classes = rng.integers(0, 4, (3000, 8))
    dist = rng.choice([0.0, 1e-4, 0.1, 0.2, 0.5], (3000, 8)) if weighted else None  # ties, and below 1e-3
    got = knn_majority(classes, dist, 4)
    for row in range(len(classes)):
        scores = [0.0] * 4
        for j in range(8):
            scores[classes[row, j]] += 1.0 / max(dist[row, j], 1e-3) if weighted else 1.0
        assert got[row] == scores.index(max(scores)), row  # the first largest: ties to the lower column


def test_no_point_seen_is_an_error():
    with pytest.raises(ValueError, match="no point is seen"):
        lift(np.array([[100.0, 0.0, 0.0]]), [(down_at(0, 0), CAM, split_labels())], IDS, [6])


def test_bad_manual_labels_name_the_file(tmp_path, taxonomy):
    listing = pd.DataFrame({"frame_id": ["f1"]})
    args = (listing, tmp_path, {"f1": down_at(0, 0)}, {"c": CAM}, {"f1": "c"}, taxonomy)
    with pytest.raises(FileNotFoundError, match="f1.png: manual label of source frame f1 is missing"):
        load_sources(*args)
    write_label(tmp_path / "f1.png", np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="f1.png: label is 10x10 but its image is 80x60"):
        load_sources(*args)
    write_label(tmp_path / "f1.png", np.full((60, 80), 10, np.uint8))
    with pytest.raises(ValueError, match=r"class ids \[10\]"):
        load_sources(*args)


def test_colour_manual_labels_are_lifted_as_their_ids(tmp_path, taxonomy):
    ids = split_labels()
    write_image(tmp_path / "f1.png", taxonomy.colorize(ids))  # what CVAT exports: RGB in the palette
    sources = load_sources(
        pd.DataFrame({"frame_id": ["f1"]}), tmp_path, {"f1": down_at(0, 0)}, {"c": CAM}, {"f1": "c"}, taxonomy
    )
    np.testing.assert_array_equal(sources[0].labels, ids)
    assert sources[0].camera is CAM  # a LabelledView: pose, camera, labels


# ---- the tie-break prior (lift.class_prior)


def test_the_occufly_prior_holds_the_papers_class_frequencies(taxonomy):
    # Hand-checked in the paper's source (segfly-paper.tex): \building@occuflyfreq 75.7457,
    # \tree@occuflyfreq 6.8357, \person@occuflyfreq 0.0002, \groundobstacles@occuflyfreq 1.7566.
    freq = {taxonomy.name_of(i): v for i, v in taxonomy.occufly_frequency.items()}
    assert (freq["building"], freq["tree"], freq["person"], freq["ground_obstacle"]) == (
        75.7457,
        6.8357,
        0.0002,
        1.7566,
    )
    prior = [taxonomy.name_of(i) for i in class_prior("occufly", taxonomy, [])]
    assert prior[:4] == ["building", "tree", "grass", "vegetation"] and prior[-1] == "person"
    assert sorted(prior) == sorted(c.name for c in taxonomy.classes if c.name != "unlabeled")


def test_the_scene_prior_ranks_classes_by_the_manual_labels_pixels(taxonomy):
    a = np.zeros((4, 5), np.uint8)  # 0 (unlabeled) is no class
    a[0, :3], a[1, :] = 6, 1  # grass 3, road 5
    b = np.full((2, 2), 4, np.uint8)  # gravel 4
    prior = class_prior("scene", taxonomy, [LabelledView(None, CAM, a), LabelledView(None, CAM, b)])
    # road, gravel, grass by pixels; the classes the labels lack after them by OccuFly's frequency
    assert prior[:5] == [1, 4, 6, taxonomy.id_of("building"), taxonomy.id_of("tree")]


def test_an_explicit_prior_is_taken_in_its_order_and_a_bad_one_is_refused(taxonomy):
    assert class_prior(["water", "road"], taxonomy, []) == [14, 1]
    with pytest.raises(ValueError, match=r"lift.class_prior: 'frequency' is not one of \['occufly', 'scene'\]"):
        class_prior("frequency", taxonomy, [])


# ---- which views vote (lift.visibility)


def test_votes_through_correspondences_equal_a_brute_force_loop():
    rng = np.random.default_rng(3)
    points = np.c_[rng.uniform(-3, 3, (300, 2)), rng.uniform(0, 1, 300)]
    frame_ids = ["f0", "f1", "f2", "f3"]
    sources = [LabelledView(down_at(x, 0.0), CAM, rng.choice(IDS, (60, 80)).astype(np.uint8)) for x in (-1, 0, 1)]
    pairs = rng.random((len(points), len(frame_ids))) < 0.6  # which frames produced each point
    visibility = Visibility.from_pairs(*np.nonzero(pairs), len(points), frame_ids)
    source_ids = ["f2", "f0", "f3"]  # the sources in listing order, not the reconstruction's
    votes = vote(points, sources, IDS, LiftSettings(), seen_by_sources(visibility, source_ids))
    brute = np.zeros((len(points), len(IDS)), int)
    for p in range(len(points)):
        for k, frame in enumerate(source_ids):
            if not pairs[p, frame_ids.index(frame)]:
                continue
            pose, camera, labels = sources[k]
            ((u, v),) = project(points[p : p + 1], pose, camera)[0]
            if -0.5 <= u < camera.width - 0.5 and -0.5 <= v < camera.height - 0.5:
                brute[p, list(IDS).index(labels[int(np.floor(v + 0.5)), int(np.floor(u + 0.5))])] += 1
    assert brute.sum() > 300 and (brute.sum(axis=1) == 0).any()  # many votes, and points no source produced
    np.testing.assert_array_equal(votes, brute)


def test_the_voting_views_follow_the_geometry_or_the_setting(tmp_path):
    visibility = Visibility.from_pairs(np.array([0, 1, 1, 2]), np.array([0, 0, 1, 1]), 3, ["a", "b"])
    visibility.save(tmp_path / "visibility.npz")
    path = tmp_path / "visibility.npz"
    seen, how = voting_views("auto", path, True, ["b", "c"], 3)
    np.testing.assert_array_equal(seen[0], [1, 2])
    assert seen[1] is None and "correspondences (auto" in how and "vote by z-buffer: ['c']" in how
    assert voting_views("auto", path, False, ["b"], 3) == (
        None,
        "votes through the z-buffer test: the geometry records no correspondences",
    )
    assert voting_views("zbuffer", path, True, ["b"], 3)[0] is None
    assert voting_views("correspondences", path, False, ["b"], 3)[0][0].tolist() == [1, 2]
    seen, how = voting_views("auto", path, True, ["b"], 5)  # a cloud other than the geometry's
    assert seen is None and "is of another cloud (3 points, 5 here)" in how
    with pytest.raises(ValueError, match="lift.visibility: correspondences, but .*visibility.npz is of another cloud"):
        voting_views("correspondences", path, True, ["b"], 5)
