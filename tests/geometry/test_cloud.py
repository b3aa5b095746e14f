"""PLY and visibility sidecar I/O."""

import numpy as np
import open3d as o3d
import pytest

from segfly.base.io import write_npz
from segfly.geometry.cloud import CloudError, Visibility, read_ply, voxel_mean, write_ply


def test_ply_round_trip_and_open3d_reads_it(tmp_path):
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(1000, 3)) * 50
    label = rng.integers(0, 37, 1000).astype(np.uint8)
    normals = rng.normal(size=(1000, 3))
    write_ply(tmp_path / "c.ply", xyz, label=label, normals=normals)
    back = read_ply(tmp_path / "c.ply")
    np.testing.assert_allclose(back["xyz"], xyz.astype(np.float32))
    np.testing.assert_array_equal(back["label"], label)
    np.testing.assert_allclose(np.c_[back["nx"], back["ny"], back["nz"]], normals.astype(np.float32))
    theirs = o3d.io.read_point_cloud(str(tmp_path / "c.ply"))
    np.testing.assert_allclose(np.asarray(theirs.points), xyz.astype(np.float32), atol=1e-6)


def test_ascii_ply_is_read(tmp_path):
    path = tmp_path / "a.ply"
    path.write_text(
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
        "property float z\nproperty uchar label\nend_header\n1 2 3 6\n4 5 6 16\n"
    )
    back = read_ply(path)
    np.testing.assert_array_equal(back["xyz"], [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(back["label"], [6, 16])


def test_not_a_ply_names_the_file(tmp_path):
    path = tmp_path / "x.ply"
    path.write_text("hello")
    with pytest.raises(CloudError, match="x.ply: not a PLY file"):
        read_ply(path)


def test_visibility_pairs(tmp_path):
    points = np.array([0, 2, 2, 0, 2, 3])
    frames = np.array([1, 0, 1, 1, 0, 2])  # (0,1) and (2,0) appear twice
    vis = Visibility.from_pairs(points, frames, 4, ["a", "b", "c"])
    np.testing.assert_array_equal(vis.indptr, [0, 1, 1, 3, 4])
    np.testing.assert_array_equal(vis.seen_by(1), [0, 2])
    vis.save(tmp_path / "v.npz")
    again = Visibility.load(tmp_path / "v.npz")
    np.testing.assert_array_equal(again.indices, vis.indices)
    np.testing.assert_array_equal(again.indptr, vis.indptr)
    assert list(again.frame_ids) == ["a", "b", "c"] and again.indices.dtype == np.int32
    with np.load(tmp_path / "v.npz") as stored:
        assert stored["indices"].dtype == np.uint16  # frame indices below 65,536 stored in half the bytes


@pytest.mark.parametrize("frame_index", [65535, 65536, 200000])
def test_visibility_keeps_frame_indices_past_the_narrow_type(tmp_path, frame_index):
    vis = Visibility.from_pairs(np.array([0, 1]), np.array([3, frame_index]), 2, ["f"])
    vis.save(tmp_path / "v.npz")
    np.testing.assert_array_equal(Visibility.load(tmp_path / "v.npz").indices, [3, frame_index])


def test_npz_files_load_with_numpy_and_replace_atomically(tmp_path):
    rng = np.random.default_rng(1)
    arrays = {
        "a": rng.normal(size=(300, 3)),
        "b": rng.integers(0, 9, 5000).astype(np.uint8),
        "c": np.array(["x", "yz"]),
    }
    write_npz(tmp_path / "x.npz", **arrays)
    write_npz(tmp_path / "x.npz", **arrays)  # over an existing file
    with np.load(tmp_path / "x.npz") as stored:
        assert sorted(stored.files) == ["a", "b", "c"]
        for name, array in arrays.items():
            np.testing.assert_array_equal(stored[name], array)
            assert stored[name].dtype == array.dtype
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.npz"]


def test_visibility_pairs_match_a_set_of_pairs():
    rng = np.random.default_rng(3)
    points, frames = rng.integers(0, 50, 2000), rng.integers(0, 7, 2000)  # many repeats, in no order
    vis = Visibility.from_pairs(points, frames, 60, list("abcdefg"))
    expected = sorted(set(zip(points.tolist(), frames.tolist())))
    rows = np.repeat(np.arange(60), np.diff(vis.indptr))
    assert list(zip(rows.tolist(), vis.indices.tolist())) == expected  # per point, its frames ascending, once each
    assert vis.indptr[-1] == len(expected) and vis.indices.dtype == np.int32


def test_voxel_mean_matches_a_loop_over_voxels():
    rng = np.random.default_rng(5)
    points, owners = rng.uniform(0, 3, (800, 3)), rng.integers(0, 6, 800)
    weights = rng.integers(1, 4, 800).astype(np.float64)
    xyz, vis, voxel_of = voxel_mean(points, owners, 0.5, list("abcdef"), min_views=3, weights=weights)
    cells = {}
    for p, o, w in zip(points, owners, weights):
        cell = cells.setdefault(tuple(np.floor(p / 0.5).astype(int)), [np.zeros(3), 0.0, set()])
        cell[0] += p * w
        cell[1] += w
        cell[2].add(int(o))
    # voxel_keys order: by x, then y, then z
    kept = [cells[key] for key in sorted(cells) if len(cells[key][2]) >= 3]
    assert 0 < len(kept) < len(cells) and len(xyz) == len(kept)  # some voxels seen by too few frames dropped
    np.testing.assert_allclose(xyz, [s / w for s, w, _ in kept])
    assert [sorted(f) for _, _, f in kept] == [vis.indices[a:b].tolist() for a, b in zip(vis.indptr, vis.indptr[1:])]
    cell_of = [tuple(np.floor(p / 0.5).astype(int)) for p in points]
    assert all((voxel_of[i] == -1) == (len(cells[c][2]) < 3) for i, c in enumerate(cell_of))
    np.testing.assert_allclose(xyz[voxel_of[voxel_of >= 0]], points[voxel_of >= 0], atol=0.5 * np.sqrt(3))
