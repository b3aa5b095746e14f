"""Reconstruction: pair choice, lens conversion, rectified pair stereo, fusion, SfM, imports, bad input."""

import logging
import re

import cv2
import numpy as np
import pandas as pd
import pytest
import yaml

from segfly.base.camera import Camera, Pose, axis_angle_to_matrix
from segfly.geometry.cloud import read_ply, voxel_mean, write_ply
from segfly.recon import dense, imports, mvs_cpu, mvs_settings
from segfly.recon.sfm import ReconstructionError, image_pairs

CAM = Camera(480, 360, 400.0, 400.0, 239.6, 180.3, (-0.08, 0.04, 0.0006, -0.0004, -0.01))
NADIR = np.diag([1.0, -1.0, -1.0])  # camera x east, y south, z down: looking straight down


def nadir_pose(x, y, z, yaw_deg=0.0, tilt=(0.0, 0.0)) -> Pose:
    R = axis_angle_to_matrix([tilt[0], tilt[1], np.radians(yaw_deg)]) @ NADIR
    return Pose.from_center(R, np.array([x, y, z]))


def frame_table(centres, altitude=30.0) -> pd.DataFrame:
    rows = []
    for k, (x, y) in enumerate(centres):
        q, t = nadir_pose(x, y, altitude).quaternion, nadir_pose(x, y, altitude).t
        rows.append(
            dict(frame_id=f"f{k}", altitude_m=altitude, qw=q[0], qx=q[1], qy=q[2], qz=q[3], tx=t[0], ty=t[1], tz=t[2])
        )
    return pd.DataFrame(rows)


def test_pairs_are_overlapping_footprints_only():
    # Footprint width at 30 m: 30 * 360 / 400 = 27 m (the smaller side); half width 13.5 m.
    frames = frame_table([(0, 0), (5, 0), (10, 0), (100, 0), (105, 0)])
    pairs = image_pairs(frames, lambda row: CAM, neighbours=8, min_overlap=0.5)
    # Overlap 0.5 pairs centres closer than 0.5 * 27 m = 13.5 m: the two clusters stay apart.
    assert pairs == [(0, 1), (0, 2), (1, 2), (3, 4)]
    assert image_pairs(frames, lambda row: CAM, neighbours=1, min_overlap=0.5) == [(0, 1), (1, 2), (3, 4)]


def test_pairs_reach_across_flight_lines():
    """Along-track neighbours are nearest, yet every frame also pairs with the adjacent line."""
    frames = frame_table([(x, y) for y in (0.0, 10.0) for x in range(0, 60, 5)])
    pairs = image_pairs(frames, lambda row: CAM, neighbours=3, min_overlap=0.3)
    line = frames.frame_id.str[1:].astype(int).to_numpy() // 12
    for i in range(len(frames)):
        partners = [b if a == i else a for a, b in pairs if i in (a, b)]
        assert any(line[p] != line[i] for p in partners), f"frame {i} pairs within its line only"


def test_fitted_lens_reproduces_opencv_projection():
    """A lens sampled from cv2.projectPoints is recovered by the linear fit."""
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.6, 0.6, (500, 2))
    dist = np.array([-0.11, 0.06, 0.0009, -0.0007, -0.012])
    projected, _ = cv2.projectPoints(np.c_[xy, np.ones(len(xy))], np.zeros(3), np.zeros(3), np.eye(3), dist)
    fitted, residual = Camera.fit_distortion(xy, projected.reshape(-1, 2))
    np.testing.assert_allclose(fitted, dist, atol=1e-9)
    assert residual < 1e-12


def render_plane(camera: Camera, pose: Pose, texture: np.ndarray, metres_per_texel: float, height=0.0):
    """Grey image of the textured plane z = height (texture centred on the origin), by ray casting."""
    uv = camera.pixel_grid().reshape(-1, 2)
    rays = np.c_[camera.pixels_to_normalized(uv), np.ones(len(uv))] @ pose.R  # world directions
    s = (height - pose.center[2]) / rays[:, 2]
    ground = pose.center + s[:, None] * rays
    tx = (ground[:, 0] / metres_per_texel + texture.shape[1] / 2).astype(np.float32)
    ty = (ground[:, 1] / metres_per_texel + texture.shape[0] / 2).astype(np.float32)
    image = cv2.remap(
        texture, tx.reshape(camera.height, camera.width), ty.reshape(camera.height, camera.width), cv2.INTER_LINEAR
    )
    return image


@pytest.fixture(scope="module")
def texture():
    rng = np.random.default_rng(1)
    noise = rng.uniform(0, 255, (1500, 1500)).astype(np.float32)
    return np.clip(cv2.GaussianBlur(noise, (0, 0), 1.2) * 3 - 255, 0, 255).astype(np.uint8)


@pytest.mark.parametrize(
    "offset", [(6.0, 0.0), (-6.0, 0.0), (0.0, 6.0), (0.0, -6.0)], ids=["right", "left", "behind", "ahead"]
)
def test_pair_stereo_recovers_a_plane_whatever_the_baseline_direction(texture, offset):
    """Rectification handles horizontal and vertical baselines in both directions (flips undone)."""
    ref, other = nadir_pose(0, 0, 30), nadir_pose(offset[0], offset[1], 30, yaw_deg=2.0, tilt=(0.01, -0.01))
    images = [render_plane(CAM, p, texture, 0.05) for p in (ref, other)]
    points = mvs_cpu.pair_points(CAM, ref, other, images[0], images[1], (20.0, 45.0), mvs_cpu.MvsSettings())
    assert len(points) > 0.4 * CAM.width * CAM.height
    # One pixel of disparity is 30^2 / (400 * 6) = 0.375 m of depth here: the sub-pixel refinement
    # must get within about a tenth of a pixel, without bias (SGBM alone: 0.24 px, biased 0.22 px).
    assert np.median(np.abs(points[:, 2])) < 0.04
    assert abs(np.median(points[:, 2])) < 0.02


def test_depth_maps_and_fusion_keep_only_consistent_depths(texture, tmp_path):
    """Three views of a plane with a box: fused points lie on the true surface, with visibility."""
    poses = {f"v{k}": nadir_pose(x, y, 30) for k, (x, y) in enumerate([(0, 0), (5, 0), (0, 5), (5, 5)])}
    images = {}
    for f, p in poses.items():
        path = tmp_path / f"{f}.png"
        cv2.imwrite(str(path), cv2.cvtColor(render_plane(CAM, p, texture, 0.05), cv2.COLOR_GRAY2BGR))
        images[f] = str(path)
    ids = list(poses)
    neighbours = {f: [g for g in ids if g != f] for f in ids}
    sparse = np.array([[x, y, 0.0] for x in range(-8, 14, 2) for y in range(-8, 14, 2)], float)
    seen = {f: np.arange(len(sparse)) for f in ids}
    settings = mvs_cpu.MvsSettings(min_consistent=2, min_views=2, consistency_neighbours=3)
    cache = mvs_cpu.DepthCache(tmp_path / "depth", CAM, settings)
    paths = mvs_cpu.compute_depth_maps(ids, images, CAM, poses, sparse, seen, neighbours, cache, settings, threads=2)
    on_two = {f: np.load(p) for f, p in paths.items()}  # computed in two processes
    again = mvs_cpu.compute_depth_maps(ids, images, CAM, poses, sparse, seen, neighbours, cache, settings, threads=2)
    assert paths == again and all(p.exists() for p in paths.values())  # the second call reuses the cache
    for p in paths.values():
        p.unlink()
    mvs_cpu.compute_depth_maps(ids, images, CAM, poses, sparse, seen, neighbours, cache, settings, threads=1)
    assert all(np.array_equal(np.load(paths[f]), on_two[f]) for f in ids)  # one process: the same maps
    xyz, visibility = mvs_cpu.fuse(ids, CAM, poses, paths, neighbours, settings, tmp_path / "v", threads=2)
    xyz_1, visibility_1 = mvs_cpu.fuse(ids, CAM, poses, paths, neighbours, settings, tmp_path / "v", threads=1)
    assert np.array_equal(xyz, xyz_1) and np.array_equal(visibility.indices, visibility_1.indices)
    assert not list((tmp_path / "v").iterdir())  # the frames' voxels go once fused
    assert len(xyz) > 10000
    assert np.median(np.abs(xyz[:, 2])) < 0.04  # 10 cm voxels straddling the plane: centroids off by ~1-2 cm
    assert np.diff(visibility.indptr).min() >= 2 and set(visibility.frame_ids) == set(ids)


def test_an_interrupted_fusion_resumes_from_the_frames_voxels_on_disk(tmp_path, monkeypatch, caplog):
    poses = {f"v{k}": nadir_pose(x, y, 30) for k, (x, y) in enumerate([(0, 0), (5, 0), (0, 5)])}
    ids, neighbours = list(poses), {f: [g for g in poses if g != f] for f in poses}
    paths = {}
    for f in poses:  # true depth maps of the plane z = 0 seen from 30 m, nadir
        paths[f] = tmp_path / f"{f}.npy"
        np.save(paths[f], np.full((CAM.height, CAM.width), 30.0, np.float32))
    settings = mvs_cpu.MvsSettings(min_consistent=1, min_views=2, consistency_neighbours=2)
    whole = mvs_cpu.fuse(ids, CAM, poses, paths, neighbours, settings, tmp_path / "a")
    real = mvs_cpu.consistent_points

    def fails_on_the_last(frame_id, *args):
        if frame_id == ids[-1]:
            raise RuntimeError("killed")
        return real(frame_id, *args)

    monkeypatch.setattr(mvs_cpu, "consistent_points", fails_on_the_last)
    with pytest.raises(RuntimeError, match="killed"):
        mvs_cpu.fuse(ids, CAM, poses, paths, neighbours, settings, tmp_path / "b")
    assert len(list((tmp_path / "b").glob("*.keys.npy"))) == 2  # the frames done before the stop are kept
    monkeypatch.setattr(mvs_cpu, "consistent_points", real)
    with caplog.at_level(logging.INFO, logger="segfly.recon.mvs_cpu"):
        resumed = mvs_cpu.fuse(ids, CAM, poses, paths, neighbours, settings, tmp_path / "b")
    assert "3 views, 2 done before, 1 to check" in caplog.text
    assert len(whole[0]) > 1000 and np.array_equal(resumed[0], whole[0])
    assert np.array_equal(resumed[1].indices, whole[1].indices)
    assert not list((tmp_path / "b").iterdir())


def test_fusion_in_strips_is_one_voxel_mean_over_every_frames_voxels():
    """fuse_voxels over strips of a few hundred voxel-views gives, bit for bit, what one voxel_mean over all of
    the frames' per-voxel means gives (the memory of a strip, not of the scene)."""
    rng = np.random.default_rng(3)
    frames = [rng.uniform([-5, -5, -1], [5, 5, 1], (400, 3)) + [0.5 * k, 0, 0] for k in range(6)]
    frames[2] = np.zeros((0, 3))  # a frame none of whose depths another view confirms
    voxels = [mvs_cpu._frame_voxels(points, 0.5) for points in frames]
    keys, means, counts = (list(column) for column in zip(*voxels))
    ids = [f"f{k}" for k in range(6)]
    owners = np.concatenate([np.full(len(m), k, np.int32) for k, m in enumerate(means)])
    whole, seen, _ = voxel_mean(np.concatenate(means), owners, 0.5, ids, 2, weights=np.concatenate(counts))
    xyz, visibility = mvs_cpu.fuse_voxels(keys, means, counts, ids, 0.5, 2, strip=300)
    assert len(whole) > 100 and np.array_equal(xyz, whole)
    assert np.array_equal(visibility.indptr, seen.indptr) and np.array_equal(visibility.indices, seen.indices)
    assert np.array_equal(mvs_cpu.fuse_voxels(keys, means, counts, ids, 0.5, 2)[0], whole)  # one strip


def test_fusion_memory_counts_a_frames_samples_or_the_voxels_of_its_footprint_where_fewer():
    """Hand-computed: a coarse frame keeps every second pixel's sample (50 x 40), a fine one of the same 10 x 8 m
    footprint one mean per voxel it sees (800 voxels of 10 cm, a third more for relief)."""
    frames = pd.DataFrame({"width": [100, 1000], "height": [80, 800], "altitude_m": [10.0, 10.0]})
    settings = mvs_settings.MvsSettings()
    assert mvs_settings.fused_voxel_views(frames, pd.Series([100.0, 1000.0]), settings) == 2000 + 10400
    assert mvs_settings.fused_voxel_views(frames, None, settings) == 2000 + 200_000  # no cameras yet: samples
    asked = mvs_settings.mvs_memory_mb(frames, pd.Series([100.0, 1000.0]), settings, threads=2)
    assert asked == int(2000 + (2 * 60 * 800_000 + 16 * 12400 + 100 * mvs_settings.FUSION_STRIP) / 1e6)


def test_colmap_dense_without_cuda_says_what_to_use(tmp_path):
    if dense.pycolmap.has_cuda:
        pytest.skip("this pycolmap has CUDA")
    with pytest.raises(ReconstructionError, match="needs pycolmap built with CUDA.*use reconstruction.dense: cpu"):
        dense.colmap_mvs(pd.DataFrame({"image_path": ["a/b.jpg"], "frame_id": ["b"]}), tmp_path, tmp_path, 0.1, 3)


def test_import_refuses_a_cloud_in_another_frame(tmp_path):
    frames = frame_table([(0, 0), (10, 0)]).assign(modality="rgb", camera_id="cam", image_path=["i/f0.jpg", "i/f1.jpg"])
    poses = tmp_path / "poses.csv"
    frames[["frame_id", "qw", "qx", "qy", "qz", "tx", "ty", "tz"]].to_csv(poses, index=False)
    cloud = tmp_path / "cloud.ply"
    write_ply(cloud, np.array([[500000.0 + x, 5300000.0, 10.0] for x in range(100)]))  # UTM, not local ENU
    with pytest.raises(ReconstructionError, match=r"cloud.ply: the cloud is not in the survey's world frame"):
        imports.write_import(frames, {"cam": CAM}, cloud, poses, tmp_path / "out")
    grid = np.array([[x * 0.5, y * 0.5, 0.0] for x in range(-20, 40) for y in range(-20, 20)])
    laz = tmp_path / "cloud.laz"  # what OpenDroneMap and Pix4D export
    las = imports.laspy.create(point_format=0, file_version="1.2")
    las.header.scales, las.header.offsets = [0.001] * 3, [0.0] * 3
    las.x, las.y, las.z = grid.T
    las.write(laz)
    summary = imports.write_import(frames, {"cam": CAM}, laz, poses, tmp_path / "out", voxel_m=0.5)
    assert summary["frames"] == 2 and summary["points"] == 60 * 40
    seen = np.diff(imports.Visibility.load(tmp_path / "out" / "visibility.npz").indptr)
    assert (seen > 0).mean() > 0.3  # both frames see the middle of the grid, nobody the far corners


def test_import_pose_table_needs_its_columns(tmp_path):
    frames = frame_table([(0, 0)]).assign(modality="rgb", camera_id="cam", image_path=["i/f0.jpg"])
    poses = tmp_path / "poses.csv"
    frames[["frame_id", "qw", "tx"]].to_csv(poses, index=False)
    with pytest.raises(
        ReconstructionError, match=r"poses.csv: pose table lacks columns \['qx', 'qy', 'qz', 'ty', 'tz'\]"
    ):
        imports.read_poses(poses, frames)


def test_sfm_refines_the_poses_and_names_a_frame_that_cannot_register(survey_copy, taxonomy, tmp_path):
    from segfly.evaluate.geometry_scores import refined_pose_errors
    from segfly.inputs.manifest import scene_manifest
    from segfly.inputs.survey import load_cameras, pose_accuracy
    from segfly.recon.sfm import SfmSettings, write_sparse

    frames = scene_manifest("tiny", survey_copy, taxonomy, "train")
    rgb = frames[frames.modality == "rgb"]
    blank = rgb.image_path.iloc[3]
    cv2.imwrite(blank, np.full((240, 320, 3), 128, np.uint8))  # a lens cap: no features at all
    report = write_sparse(
        frames,
        load_cameras(survey_copy / "cameras.yaml"),
        "rgb",
        tmp_path / "sparse",
        tmp_path / "work",
        SfmSettings(min_observations=20),
        accuracy=pose_accuracy(survey_copy),
    )
    failed = report[~report.registered]
    assert list(failed.frame_id) == [rgb.frame_id.iloc[3]]
    assert rgb.frame_id.iloc[3] in (tmp_path / "sparse" / "report.md").read_text()
    refined = pd.read_parquet(tmp_path / "sparse" / "poses.parquet")
    assert len(refined) == len(rgb) - 1 and rgb.frame_id.iloc[3] not in set(refined.frame_id)
    errors = refined_pose_errors(rgb, refined, survey_copy).dropna()
    assert errors.refined_deg.median() < errors.recorded_deg.median()
    model = dense.pycolmap.Reconstruction(str(tmp_path / "sparse" / "model"))  # COLMAP reads it back
    assert model.num_reg_images() == len(rgb) - 1 and model.num_points3D() > 200

    # The model imported without a dense cloud (a COLMAP user's sparse/0): densified by our MVS.
    from segfly.evaluate.geometry_scores import surface_distance

    (tmp_path / "as_text").mkdir()
    model.write_text(str(tmp_path / "as_text"))  # COLMAP's text format reads the same
    summary = imports.write_import(
        frames,
        load_cameras(survey_copy / "cameras.yaml"),
        None,
        tmp_path / "as_text",
        tmp_path / "import",
        mvs=mvs_cpu.MvsSettings(min_views=2),
    )
    assert summary["densified"] and summary["frames"] == len(rgb) - 1
    points = read_ply(tmp_path / "import" / "points.ply")["xyz"]
    assert len(points) > 1000 and np.median(surface_distance(points, survey_copy)) < 0.15
    pd.read_parquet(tmp_path / "import" / "poses.parquet").to_csv(tmp_path / "poses.csv", index=False)
    with pytest.raises(ReconstructionError, match="a pose table needs a dense cloud"):
        imports.write_import(frames, {}, None, tmp_path / "poses.csv", tmp_path / "x")


def test_stereo_neighbours_prefer_a_useful_triangulation_angle():
    """f1 (6 m away) beats f2 (0.5 m away: a tiny angle) although f2 shares more points with f0."""
    rng = np.random.default_rng(2)
    sparse = np.c_[rng.uniform(-5, 5, (300, 2)), np.zeros(300)]
    centres = np.array([[0.0, 0, 30], [6.0, 0, 30], [0.5, 0, 30], [0.0, 0, 60]])
    seen = {"f0": np.arange(300), "f1": np.arange(0, 200), "f2": np.arange(0, 300), "f3": np.arange(0, 250)}
    neighbours = mvs_cpu.choose_neighbours(["f0", "f1", "f2", "f3"], centres, sparse, seen, 3, min_angle_deg=5.0)
    assert neighbours["f0"][0] == "f1"
    assert neighbours["f0"][-1] == "f3"  # twice as far: a different scale, ranked last


def test_a_footprint_overlap_is_the_shared_share_of_two_nadir_footprints():
    """CAM at 30 m sees 36 x 27 m (30 x 480 / 400 by 30 x 360 / 400): 9 m along its image y leave 2/3 of it shared,
    and 9 m along x as well leave 3/4 x 2/3; a frame beyond the footprint shares nothing."""
    a = nadir_pose(0, 0, 30)
    assert mvs_cpu.footprint_overlap(a, nadir_pose(0, -9, 30), CAM, 30.0) == pytest.approx(2 / 3)
    assert mvs_cpu.footprint_overlap(a, nadir_pose(9, 9, 30), CAM, 30.0) == pytest.approx(3 / 4 * 2 / 3)
    assert mvs_cpu.footprint_overlap(a, nadir_pose(40, 0, 30), CAM, 30.0) == 0.0


def test_reference_views_thin_each_flight_line_to_the_overlap_asked():
    """Two lines of 8 frames 5.4 m apart (80 % forward overlap of the 27 m footprint side): at 0.55 every second
    frame of a line is kept (60 % between kept frames), each line's first and the last frame too; at 1 all."""
    centres = [(0.0, -5.4 * k) for k in range(8)] + [(20.0, -5.4 * k) for k in reversed(range(8))]
    ids = [f"f{k}" for k in range(16)]
    poses = {f: nadir_pose(x, y, 30) for f, (x, y) in zip(ids, centres)}
    heights = dict.fromkeys(ids, 30.0)
    kept = mvs_cpu.reference_views(ids, poses, CAM, heights, 0.55)
    assert kept == ["f0", "f2", "f4", "f6", "f7", "f8", "f10", "f12", "f14", "f15"]
    overlaps = [mvs_cpu.footprint_overlap(poses[a], poses[b], CAM, 30.0) for a, b in zip(kept, kept[1:])]
    assert all(o >= 0.55 for o in overlaps[:3]) and mvs_cpu.reference_views(ids, poses, CAM, heights, 1.0) == ids


def test_mvs_settings_for_every_modality_and_for_one():
    mvs = {"block_size": 7, "scale": 0.8, "rgb": {"scale": 0.5, "fusion_stride": 1}, "thermal": {"min_views": 3}}
    assert mvs_settings.modality_settings(mvs, "rgb") == {"block_size": 7, "scale": 0.5, "fusion_stride": 1}
    assert mvs_settings.modality_settings(mvs, "thermal") == {"block_size": 7, "scale": 0.8, "min_views": 3}
    assert mvs_settings.modality_settings({}, "rgb") == {}


def _neighbours_by_loops(frame_ids, centres, sparse_xyz, seen, count, min_angle_deg):
    """choose_neighbours as first written, point by point and candidate by candidate: the reference."""
    out = {}
    for k, f in enumerate(frame_ids):
        shared = np.zeros(len(frame_ids), int)
        for p in seen[f]:
            for c, g in enumerate(frame_ids):
                shared[c] += int((seen[g] == p).sum())
        shared[k] = 0
        candidates = np.flatnonzero(shared >= 20)
        scores = []
        for c in candidates:
            common = np.intersect1d(seen[f], seen[frame_ids[c]])[:200]
            a, b = sparse_xyz[common] - centres[k], sparse_xyz[common] - centres[c]
            na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
            angle = np.degrees(np.median(np.arccos(np.clip((a * b).sum(1) / (na * nb), -1, 1))))
            scale = abs(np.log(np.median(na) / np.median(nb)))
            scores.append(shared[c] * min(angle / min_angle_deg, 1.0) ** 2 * np.exp(-4.0 * scale))
        out[f] = [frame_ids[c] for c in candidates[np.argsort(scores)[::-1][:count]]]
    return out


def test_stereo_neighbours_match_a_loop_over_points_and_candidates():
    """Overlapping footprints along two lines at two heights, points seen twice by a frame now and then (COLMAP
    tracks do that), groups of odd and even size, more than 200 shared points, frames sharing too few."""
    rng = np.random.default_rng(4)
    sparse = np.c_[rng.uniform(0, 60, (1500, 2)), rng.uniform(0, 3, 1500)]
    centres = np.array([[x, y, z] for z in (30.0, 45.0) for y in (10.0, 30.0) for x in range(0, 60, 8)])
    ids = [f"f{k}" for k in range(len(centres))]
    seen = {}
    for f, c in zip(ids, centres):
        near = np.flatnonzero(np.abs(sparse[:, :2] - c[:2]).max(axis=1) < 0.4 * c[2])
        near = near[rng.random(len(near)) < 0.8]
        seen[f] = rng.permutation(np.concatenate([near, rng.choice(near, 3)]))  # in keypoint order, 3 twice
    seen["f0"] = seen["f0"][:15]  # shares fewer than 20 points with anyone
    expected = _neighbours_by_loops(ids, centres, sparse, seen, 4, 5.0)
    assert mvs_cpu.choose_neighbours(ids, centres, sparse, seen, 4, 5.0) == expected
    assert expected["f0"] == [] and all(len(expected[f]) == 4 for f in ids[1:])


def test_sfm_stops_with_the_failed_frames_named_when_most_cannot_register(survey_copy, taxonomy, tmp_path):
    """Too few matches everywhere (here: a bar no frame clears) stops the scene instead of passing on a
    model of a few frames."""
    from segfly.inputs.manifest import scene_manifest
    from segfly.inputs.survey import load_cameras
    from segfly.recon.sfm import SfmSettings, write_sparse

    frames = scene_manifest("tiny", survey_copy, taxonomy, "train")
    first = frames[frames.modality == "rgb"].frame_id.iloc[0]
    with pytest.raises(
        ReconstructionError,
        match=rf"rgb: only 0 of \d+ frames registered \(failed: \['{first}'.*"
        "too few matches",
    ):
        write_sparse(
            frames,
            load_cameras(survey_copy / "cameras.yaml"),
            "rgb",
            tmp_path / "sparse",
            tmp_path / "work",
            SfmSettings(min_observations=10**6, rounds=1, start="recorded"),
        )
    assert not (tmp_path / "sparse" / "poses.parquet").exists()


def test_sfm_start_and_priors_follow_the_stated_pose_accuracy():
    from segfly.recon.sfm import SfmSettings, choose_start

    rtk = {"source": "rtk", "position_m": 0.02, "attitude_deg": 0.1}
    gnss = {"source": "gnss", "position_m": 3.0, "attitude_deg": 2.0}
    choice = choose_start(SfmSettings(), rtk)
    assert (choice.start, choice.prior_std_m) == ("recorded", 0.05)  # RTK: centimetres, at least 5 cm
    assert "rtk poses within 0.02 m and 0.1 deg, within 0.3 m and 0.5 deg" in choice.reason
    choice = choose_start(SfmSettings(), gnss)
    assert (choice.start, choice.prior_std_m) == ("incremental", 3.0)
    assert "not within 0.3 m and 0.5 deg" in choice.reason
    # Attitude alone too poor (a good GNSS fix, a compass degrees off): incremental as well.
    assert choose_start(SfmSettings(), {**rtk, "attitude_deg": 1.5}).start == "incremental"
    choice = choose_start(SfmSettings(), None)
    assert (choice.start, choice.prior_std_m) == ("incremental", 3.0) and "states no pose_accuracy" in choice.reason
    # Set in the config: that start and that prior, whatever the survey states.
    choice = choose_start(SfmSettings(start="recorded", prior_position_std_m=2.0), gnss)
    assert (choice.start, choice.prior_std_m) == ("recorded", 2.0)
    assert choice.reason == "start: recorded is set in the config"


@pytest.fixture
def consumer_survey(survey_copy, taxonomy):
    """The tiny survey as a drone without RTK records it (gnss: consumer): the same images and truth,
    the recorded poses and the stated accuracy of the consumer setting."""
    from conftest import tiny_config

    from segfly.base.io import write_csv, write_yaml
    from segfly.inputs.survey import poses_table
    from segfly.synth.generate import plan_frames
    from segfly.synth.world import generate_world

    cfg = tiny_config(gnss="consumer")
    world = generate_world(cfg.seed, taxonomy, cfg.size_m, cfg.ground_margin())
    _, recorded, _ = plan_frames(cfg, world.terrain_height)
    write_csv(survey_copy / "poses.csv", poses_table(recorded))
    metadata = yaml.safe_load((survey_copy / "survey.yaml").read_text())
    write_yaml(survey_copy / "survey.yaml", {**metadata, "pose_accuracy": cfg.pose_accuracy()})
    return survey_copy


def test_sfm_starts_incremental_without_rtk_and_switches_when_the_recorded_poses_fit_poorly(
    consumer_survey, taxonomy, tmp_path
):
    """Stated consumer GNSS: auto starts from incremental mapping, and the poses come out right up to a
    similarity. A survey that claims RTK but is metres off: auto tries the recorded poses under RTK
    priors, and a last round above switch_error_px switches (this small block converges to 0.4-0.6 px
    either way, so the limit is set below that here; the default's figures are in the README)."""
    from segfly.base.camera import Similarity
    from segfly.inputs.manifest import scene_manifest
    from segfly.inputs.survey import load_cameras, pose_accuracy, pose_of
    from segfly.recon.sfm import SfmSettings, write_sparse
    from segfly.synth.truth import true_poses

    frames = scene_manifest("tiny", consumer_survey, taxonomy, "train")
    cameras, true = load_cameras(consumer_survey / "cameras.yaml"), true_poses(consumer_survey)

    def similarity_error(poses: dict) -> float:
        ids = sorted(poses)
        source, target = np.array([poses[f].center for f in ids]), np.array([true[f].center for f in ids])
        return float(np.median(np.linalg.norm(Similarity.fit(source, target).apply(source) - target, axis=1)))

    write_sparse(
        frames,
        cameras,
        "rgb",
        tmp_path / "sparse",
        tmp_path / "work",
        SfmSettings(),
        accuracy=pose_accuracy(consumer_survey),
    )
    report = (tmp_path / "sparse" / "report.md").read_text()
    assert report.startswith("SfM start: incremental (auto: the survey states gnss poses within 1.53 m and 1.5 deg")
    refined = {r.frame_id: pose_of(r) for r in pd.read_parquet(tmp_path / "sparse" / "poses.parquet").itertuples()}
    recorded = {r.frame_id: pose_of(r) for r in frames[frames.modality == "rgb"].itertuples()}
    assert len(refined) == len(recorded) and similarity_error(refined) < 0.2 < similarity_error(recorded)

    claimed_rtk = {"source": "rtk", "position_m": 0.03, "attitude_deg": 0.1}
    write_sparse(
        frames,
        cameras,
        "rgb",
        tmp_path / "claimed",
        tmp_path / "work",
        SfmSettings(switch_error_px=0.3),
        accuracy=claimed_rtk,
    )
    summary = yaml.safe_load((tmp_path / "claimed" / "summary.yaml").read_text())
    assert summary["start"] == "incremental" and re.search(
        r"but the recorded poses still fit poorly by round 2 \(0\.\d+ px mean reprojection error, "
        r"limit 0.3;.*switched to incremental mapping",
        summary["reason"],
    )


def test_sfm_of_the_same_frames_gives_the_same_model_run_after_run(survey_copy, taxonomy, tmp_path):
    """COLMAP's RANSAC (two-view verification, mapping) is seeded: without it the worker threads' draws made
    each rebuild's model differ (Brighton: 15 of 59 pairs verified differently). The poses agree to 1e-8: Ceres's
    two-thread reductions may sum in another order (seen: 1.4e-10 apart), a RANSAC difference moves them by far more."""
    from segfly.inputs.manifest import scene_manifest
    from segfly.inputs.survey import load_cameras
    from segfly.recon.sfm import SfmSettings, reconstruct_sparse

    frames = scene_manifest("tiny", survey_copy, taxonomy, "train")
    rgb = frames[frames.modality == "rgb"]
    camera = load_cameras(survey_copy / "cameras.yaml")[rgb.camera_id.iloc[0]]
    settings = SfmSettings(start="incremental", min_observations=20)
    models = [reconstruct_sparse(rgb, camera, tmp_path / f"run{k}", settings, threads=2)[0] for k in (0, 1)]
    poses = [{name: (p.R, p.t) for name, p in m.poses().items()} for m in models]
    assert poses[0].keys() == poses[1].keys() and len(poses[0]) >= len(rgb) - 1
    for name, (R, t) in poses[0].items():
        np.testing.assert_allclose(R, poses[1][name][0], rtol=0, atol=1e-8)
        np.testing.assert_allclose(t, poses[1][name][1], rtol=0, atol=1e-8)
