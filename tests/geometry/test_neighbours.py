"""The grid search for every point's k nearest points, against a brute-force search and scipy's k-d tree."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from segfly.geometry.neighbours import nearest_of_every_point


def brute_force(points, k):
    """Every pair's squared distance (summed x, y, z), each row sorted by (distance, index)."""
    p = np.asarray(points, np.float64)
    d = p[:, None, :] - p[None, :, :]
    d2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
    index = np.broadcast_to(np.arange(len(p)), d2.shape)
    order = np.lexsort((index, d2), axis=1)
    return order[:, : min(k, len(p))]


def clouds():
    rng = np.random.default_rng(7)
    ground = np.c_[rng.uniform(0, 20, (500, 2)), rng.normal(0, 0.05, 500)]
    wall = np.c_[np.full(80, 10.0), rng.uniform(0, 5, 80), rng.uniform(0, 8, 80)]  # many points in a few columns
    g = np.arange(0, 4.0, 0.2)
    grid = np.array([[x, y, 0.0] for x in g for y in g])  # equal distances everywhere
    return {
        "ground and a wall": np.r_[ground, wall],
        "a 0.2 m grid": grid,
        "duplicates": np.r_[ground[:100], ground[:40], ground[:3]],
        "float32, far from the origin": (ground + [431_000.0, 5_640_000.0, 30.0]).astype(np.float32),
        "along one line": np.c_[rng.uniform(0, 50, 120), np.zeros(120), np.zeros(120)],
        "one place": np.zeros((12, 3)),
        "a sparse and a dense patch": np.r_[ground[:50] * 10, ground[50:] * 0.1],
    }


@pytest.mark.parametrize("name", list(clouds()))
@pytest.mark.parametrize("k", [1, 8, 30])
def test_equals_a_brute_force_search(name, k):
    points = clouds()[name]
    got = nearest_of_every_point(points, k)
    assert got.dtype == np.int32 and got.shape == (len(points), min(k, len(points)))
    np.testing.assert_array_equal(got, brute_force(points, k))


def test_matches_the_k_d_tree_where_no_two_points_are_equally_distant():
    rng = np.random.default_rng(3)
    points = np.c_[rng.uniform(0, 100, (20_000, 2)), rng.normal(0, 0.3, 20_000)]
    got = nearest_of_every_point(points, 8)
    np.testing.assert_array_equal(got, cKDTree(points).query(points, k=8)[1])


def test_more_neighbours_than_points_and_an_empty_cloud():
    points = np.array([[0.0, 0, 0], [1.0, 0, 0], [3.0, 0, 0]])
    np.testing.assert_array_equal(nearest_of_every_point(points, 8), [[0, 1, 2], [1, 0, 2], [2, 1, 0]])
    assert nearest_of_every_point(np.zeros((0, 3)), 8).shape == (0, 0)


def test_a_point_without_coordinates_is_named():
    points = np.zeros((5, 3))
    points[2, 1] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite coordinates"):
        nearest_of_every_point(points, 3)
