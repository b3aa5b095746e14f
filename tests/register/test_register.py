"""RGB-thermal registration: ICP of clouds, registered poses, box and depth warps, the evaluation."""

import cv2
import numpy as np
import pandas as pd
import pytest

from segfly.base.camera import Camera, Pose, Similarity, axis_angle_to_matrix, rotation_angle_deg
from segfly.geometry.icp import IcpSettings, RegistrationError, align, registered_poses
from segfly.inputs.manifest import pose_table
from segfly.register import warp
from segfly.register.scene import register_scene


def terrain(seed=0, size=60.0, step=0.1) -> np.ndarray:
    """A ground surface with relief in both directions and a few box buildings (ICP needs 3D structure)."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(0, size, step), np.arange(0, size, step))
    z = 0.8 * np.sin(x / 7.0) + 0.6 * np.cos(y / 5.0)
    for cx, cy, h in rng.uniform([5, 5, 3], [size - 5, size - 5, 9], (8, 3)):
        z = np.where((np.abs(x - cx) < 3) & (np.abs(y - cy) < 4), z + h, z)
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def nadir(x, y, z) -> Pose:
    return Pose.from_center(np.diag([1.0, -1.0, -1.0]), [x, y, z])


TRUE = Similarity(1.0015, axis_angle_to_matrix(np.radians([0.15, -0.1, 0.3])), np.array([0.6, -0.4, 0.25]))


def thermal_world(points: np.ndarray, transform: Similarity, noise_m=0.03, seed=1) -> np.ndarray:
    """The cloud as a thermal reconstruction would have it: ``T^-1`` applied, noise added."""
    inverse = (points - transform.t) @ transform.R / transform.scale
    return inverse + np.random.default_rng(seed).normal(0, noise_m, inverse.shape)


def test_icp_recovers_a_known_similarity_and_the_registered_poses():
    rgb = terrain()
    thermal = thermal_world(rgb[::3], TRUE)
    alignment = align(thermal, rgb, IcpSettings(voxels_m=(1.0, 0.4, 0.2)))
    T = alignment.transform
    assert abs(T.scale - TRUE.scale) < 2e-4
    assert rotation_angle_deg(T.R @ TRUE.R.T) < 0.02
    centre = np.array([30.0, 30.0, 0.0])  # compare where the data is, not at the origin
    assert np.linalg.norm(T.apply(centre[None]) - TRUE.apply(centre[None])) < 0.02
    assert alignment.fitness > 0.9 and not alignment.problems(IcpSettings())

    # A camera 40 m up: its pose in the thermal reconstruction, registered, is the true pose again.
    true_pose = nadir(25, 35, 40)
    in_thermal = Pose.from_center(true_pose.R @ TRUE.R, thermal_world(true_pose.center[None], TRUE, 0.0)[0])
    registered = registered_poses({"f": in_thermal}, T)["f"]
    assert np.linalg.norm(registered.center - true_pose.center) < 0.03
    assert rotation_angle_deg(registered.R @ true_pose.R.T) < 0.02


def test_the_finest_level_follows_the_tie_points_not_a_biased_dense_cloud():
    rgb = terrain()
    truth = thermal_world(rgb[::3], TRUE)
    dense = truth + [0.0, 0.0, 0.06]  # dense thermal depths 6 cm short of the cameras' own geometry
    tie = truth[::20]  # SfM points: sparse, but triangulated with the cameras
    settings = IcpSettings(voxels_m=(1.0, 0.4, 0.2))
    centre = np.array([[30.0, 30.0, 0.0]])
    with_ties = align(dense, rgb, settings, tie_points=tie)
    without = align(dense, rgb, settings)
    assert with_ties.levels[-1]["fit"] == "similarity, tie points"
    assert np.linalg.norm(with_ties.transform.apply(centre) - TRUE.apply(centre)) < 0.02
    assert np.linalg.norm(without.transform.apply(centre) - TRUE.apply(centre)) > 0.04


def test_rigid_icp_keeps_unit_scale():
    rgb = terrain()
    alignment = align(thermal_world(rgb[::3], TRUE), rgb, IcpSettings(voxels_m=(1.0, 0.4), scale=False))
    assert alignment.transform.scale == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("case, reason", [("scaled", "scale 0.769"), ("elsewhere", "fitness")])
def test_a_cloud_that_does_not_fit_is_refused_with_the_scene_named(tmp_path, case, reason):
    rgb = terrain()
    if case == "scaled":  # what a wrong thermal focal length does: depths, so the cloud, 30 % too large
        thermal = (rgb[::3] - rgb.mean(0)) * 1.3 + rgb.mean(0)
    else:  # another place entirely (the thermal folder of another flight)
        thermal = terrain(seed=7)[::3] * [1, 1, 3] + [0, 0, 5]
    poses = pose_table({"thermal_0": nadir(30, 30, 40)})
    with pytest.raises(RegistrationError, match=f"scene demo: the thermal cloud does not align.*{reason}") as error:
        register_scene("demo", thermal, rgb, poses, {}, tmp_path / "registration", IcpSettings(voxels_m=(1.0, 0.4)))
    assert "thermal calibration" in str(error.value)
    assert not (tmp_path / "registration").exists()  # nothing half-built for the thermal stages to use


def test_register_scene_writes_registered_poses(tmp_path):
    rgb = terrain()
    true_pose = nadir(25, 35, 40)
    in_thermal = Pose.from_center(true_pose.R @ TRUE.R, thermal_world(true_pose.center[None], TRUE, 0.0)[0])
    out = tmp_path / "registration"
    register_scene(
        "demo",
        thermal_world(rgb[::3], TRUE),
        rgb,
        pose_table({"thermal_0": in_thermal}),
        {"thermal": Camera(64, 48, 50, 50, 31.5, 23.5)},
        out,
        IcpSettings(voxels_m=(1.0, 0.4, 0.2)),
    )
    table = pd.read_parquet(out / "poses.parquet")
    assert list(table.frame_id) == ["thermal_0"]
    assert np.allclose(table[["tx", "ty", "tz"]].to_numpy()[0], true_pose.t, atol=0.05)
    report = (out / "report.md").read_text()
    assert "fitness" in report and "scale" in report
    assert (out / "cameras.yaml").exists() and (out / "transform.yaml").exists()


# ---- warps
def ground_plane(size=80.0, step=0.05) -> np.ndarray:
    x, y = np.meshgrid(np.arange(-size / 2, size / 2, step), np.arange(-size / 2, size / 2, step))
    return np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)


THERMAL = Camera(160, 128, 180.0, 180.0, 80.3, 63.8, (-0.24, 0.14, 0.001, 0.0012, -0.04))
RGB = Camera(320, 240, 243.0, 243.0, 160.2, 119.6, (-0.09, 0.05, 0.0008, -0.0005, -0.01))


def plane_reference(twin: warp.Twin) -> np.ndarray:
    """Brute force: each thermal pixel's ray cut with z = 0, the point projected by cv2.projectPoints."""
    grid = twin.thermal_camera.pixel_grid().reshape(-1, 2)
    xy = twin.thermal_camera.pixels_to_normalized(grid)
    rays = np.concatenate([xy, np.ones((len(xy), 1))], axis=1) @ twin.thermal_pose.R  # world directions
    centre = twin.thermal_pose.center
    points = centre + rays * (-centre[2] / rays[:, 2:3])
    rvec, _ = cv2.Rodrigues(twin.rgb_pose.R)
    uv, _ = cv2.projectPoints(points, rvec, twin.rgb_pose.t, twin.rgb_camera.K, np.array(twin.rgb_camera.dist))
    return uv.reshape(*twin.thermal_camera.pixel_grid().shape)


def test_depth_warp_matches_the_exact_plane_mapping():
    # The twins 0.8 m apart and slightly rotated against each other (an unsynchronised pair).
    twin = warp.Twin(
        Pose.from_center(
            np.diag([1.0, -1.0, -1.0]) @ axis_angle_to_matrix(np.radians([0.4, 0.2, 1.0])), [0.8, -0.3, 30.0]
        ),
        THERMAL,
        nadir(0, 0, 30),
        RGB,
    )
    maps = warp.depth_maps(ground_plane(), twin)
    reference = plane_reference(twin)
    error = np.hypot(maps[0] - reference[..., 0], maps[1] - reference[..., 1])
    assert np.median(error) < 0.05 and np.percentile(error, 99) < 0.3


def test_box_warp_with_distortion_transfer_is_exact_for_aligned_twins_and_the_ablation_is_not():
    # Same centre and attitude, a flat scene: the undistorted planes differ by scale and offset only.
    twin = warp.Twin(nadir(0, 0, 30), THERMAL, nadir(0, 0, 30), RGB)
    reference = plane_reference(twin)
    box = warp.box_maps(ground_plane(), twin)
    error = np.hypot(box[0] - reference[..., 0], box[1] - reference[..., 1])
    assert np.percentile(error, 99) < 0.5
    # The paper's ablation: the RGB box resized to the thermal frame. The barrel's undistorted frame
    # reaches the box at its corners, so they land right; the lens left in bends the edges between.
    plain = warp.box_maps(ground_plane(), twin, distortion_transfer=False)
    ablation = np.hypot(plain[0] - reference[..., 0], plain[1] - reference[..., 1])
    assert max(ablation[0, 0], ablation[0, -1], ablation[-1, 0], ablation[-1, -1]) < 0.6
    assert min(ablation[64, 0], ablation[0, 80], ablation[64, -1], ablation[-1, 80]) > 2.5


def test_depth_warp_leaves_what_the_rgb_camera_cannot_see_empty():
    ground = ground_plane(40.0, 0.05)
    x, y = np.meshgrid(np.arange(-1, 1, 0.05), np.arange(-1, 1, 0.05))
    pillar = np.stack([x.ravel() + 3.0, y.ravel(), np.full(x.size, 10.0)], axis=1)  # a 2 m roof, 10 m up
    points = np.concatenate([ground, pillar])
    twin = warp.Twin(nadir(0, 0, 30), THERMAL, nadir(6, 0, 30), RGB)  # RGB sees under the roof's other side
    maps = warp.depth_maps(points, twin)
    empty = maps[0] < -1
    assert 0 < empty.mean() < 0.05
    image = np.full((RGB.height, RGB.width, 3), 200, np.uint8)
    assert (warp.apply(image, maps)[empty] == 0).all() and (warp.apply(image, maps)[~empty] > 0).all()


def test_unknown_warp_is_named():
    with pytest.raises(ValueError, match="registration.warp: 'affine'"):
        warp.warp_maps("affine", ground_plane(), warp.Twin(nadir(0, 0, 30), THERMAL, nadir(0, 0, 30), RGB))


def test_aligned_images_and_evaluation_of_a_tiny_survey_at_true_poses(tiny_survey, taxonomy, tmp_path):
    """With true poses the warps are limited by the cloud only: the box warp scores high, the depth
    warp at least as high, dropping the distortion transfer costs accuracy and pixels; the images are written."""
    from segfly.base.io import read_image
    from segfly.evaluate.alignment_scores import evaluate_registration
    from segfly.evaluate.oracle import oracle_cloud
    from segfly.inputs.manifest import frame_poses, scene_manifest
    from segfly.inputs.survey import load_cameras
    from segfly.register.scene import write_aligned
    from segfly.synth import truth

    frames = scene_manifest("tiny", tiny_survey, taxonomy, "test")
    points = oracle_cloud(tiny_survey, frames[frames.modality == "rgb"], voxel_m=0.1, stride=2)[0]
    poses, cameras = truth.true_poses(tiny_survey), load_cameras(tiny_survey / "cameras.yaml")
    thermal = frames[frames.modality == "thermal"]
    table = write_aligned(points, frames, thermal, poses, cameras, "depth", tmp_path / "aligned")
    assert list(table.frame_id) == list(thermal.frame_id) and (table.valid_fraction > 0.9).all()
    image = read_image(tmp_path / "aligned" / f"{thermal.frame_id.iloc[0]}.png")
    assert image.shape == (cameras["thermal"].height, cameras["thermal"].width, 3)

    stages = {"recorded": frame_poses(thermal), "true": {f: poses[f] for f in thermal.frame_id}}
    tables = evaluate_registration(
        points,
        frames,
        poses,
        cameras,
        stages,
        tiny_survey,
        taxonomy,
        tmp_path / "evaluation",
        frames_per_altitude=4,
        check_frames=1,
    )
    warps = tables["warps"].set_index(["warp", "altitude"]).accuracy
    assert warps["box", "combined"] > 0.9
    assert warps["depth", "combined"] >= warps["box", "combined"] - 0.005
    assert warps["box, no distortion transfer", "combined"] < warps["box", "combined"] - 0.01
    errors = tables["poses"].set_index(["poses", "altitude_m"])
    assert errors.loc[("true", "all"), "median_m"] == 0 and errors.loc[("recorded", "all"), "median_m"] > 1.0
    assert len(list((tmp_path / "evaluation" / "checks").glob("*.png"))) == 1
    assert (tmp_path / "evaluation" / "warps.md").exists()
    within = tables["within_px"].set_index(["warp", "altitude"])  # checkpoints against the true correspondence
    assert (
        within.loc[("depth", "combined"), "within_1px"] > 0.95 and within.loc[("box", "combined"), "within_3px"] > 0.95
    )
    assert within.loc[("box, no distortion transfer", "combined"), "within_1px"] < 0.2  # its lens left in: px off
    assert (tmp_path / "evaluation" / "within_px.md").exists()


def test_a_thermal_view_without_cloud_gets_a_black_aligned_image(tmp_path):
    from segfly.base.io import read_image, write_image
    from segfly.register.scene import write_aligned

    write_image(tmp_path / "rgb.png", np.full((RGB.height, RGB.width, 3), 90, np.uint8))
    frames = pd.DataFrame(
        {
            "frame_id": ["r", "t"],
            "modality": ["rgb", "thermal"],
            "camera_id": ["rgb", "thermal"],
            "pair_id": ["t", "r"],
            "image_path": [str(tmp_path / "rgb.png"), ""],
        }
    )
    poses = {"r": nadir(500, 500, 30), "t": nadir(500, 500, 30)}  # far from the cloud
    table = write_aligned(
        ground_plane(20.0, 0.1),
        frames,
        frames.iloc[1:],
        poses,
        {"rgb": RGB, "thermal": THERMAL},
        "box",
        tmp_path / "aligned",
    )
    assert table.valid_fraction.tolist() == [0.0]
    assert read_image(tmp_path / "aligned" / "t.png").max() == 0


# ---- the warp sweep (the warp default by measurement)
def test_a_sweep_case_is_the_workflows_synthetic_scene_with_the_lens_and_tilt_replaced():
    from segfly.evaluate.sweep_cases import SweepSettings, case_config, case_name

    settings = SweepSettings(k1=(-0.05, -0.3), tilt_deg=(0, 20), size_m=30, altitude_m=35, seed=9)
    assert list(settings.cases()) == ["k1_-0.05_tilt_0", "k1_-0.05_tilt_20", "k1_-0.30_tilt_0", "k1_-0.30_tilt_20"]
    assert SweepSettings.from_dict({"k1": [-0.1], "frames": 3}) == SweepSettings(k1=(-0.1,), frames=3)
    synthetic = {
        "size_m": 100,
        "speed_mps": 4.0,
        "thermal_camera": {
            "width": 320,
            "height": 256,
            "fx": 360.0,
            "fy": 360.0,
            "cx": 160.0,
            "cy": 128.0,
            "k1": -0.24,
            "k2": 0.14,
            "p1": 0.0,
            "p2": 0.0,
            "k3": -0.04,
        },
        "scenes": {"synth_rgbt": {"tilt_deg": 10}},
    }
    cfg = case_config(synthetic, -0.3, 20, settings)
    assert (cfg.thermal, cfg.seed, cfg.size_m, cfg.altitudes_m, cfg.tilt_deg) == (True, 9, 30, [35], 20.0)
    assert cfg.speed_mps == 4.0 and cfg.thermal_camera == {**synthetic["thermal_camera"], "k1": -0.3}
    assert case_name(-0.15, 10.0) == "k1_-0.15_tilt_10"


def _sweep_rows(box, depth):
    return pd.DataFrame(
        [
            dict(thermal_k1=k, tilt_deg=0.0, warp=w, frames=8, accuracy=a, fwmiou=a - 0.05, filled_fraction=0.99)
            for k, (b, d) in zip((-0.05, -0.3), zip(box, depth))
            for w, a in (("box", b), ("depth", d))
        ]
    )


def test_the_sweep_keeps_the_papers_warp_unless_the_other_leads_by_more_than_half_a_point():
    from segfly.evaluate.warp_sweep import verdict

    summary, preferred = verdict(_sweep_rows(box=(0.97, 0.95), depth=(0.97, 0.959)))  # mean lead 0.45 points
    assert preferred == "box"
    row = summary.set_index("warp").loc["box"]
    assert row.cases == 2 and abs(row.mean_accuracy - 0.96) < 1e-12 and row.min_accuracy == 0.95
    assert verdict(_sweep_rows(box=(0.97, 0.95), depth=(0.97, 0.962)))[1] == "depth"  # lead 0.6 points
    assert verdict(_sweep_rows(box=(0.99, 0.99), depth=(0.90, 0.90)))[1] == "box"
    with pytest.raises(ValueError, match="no scores of the 'depth' warp"):
        verdict(_sweep_rows(box=(0.97, 0.95), depth=(0.97, 0.96)).query("warp == 'box'"))


def test_the_sweep_table_lists_every_case_and_names_the_verdict():
    from segfly.evaluate.warp_sweep import gather, sweep_markdown

    cases, summary, preferred = gather([_sweep_rows(box=(0.97, 0.95), depth=(0.98, 0.99))])
    text = sweep_markdown(cases, summary, preferred)
    assert "| -0.30 | 0.00 | 95.00 | 99.00 |" in text and "| box | 2 | 0.9600 | 0.9500 |" in text
    assert "**depth**" in text and len(cases) == 4


def test_the_warp_sweep_target_plans_a_job_per_case(tmp_path):
    import re

    from support.projects import make_project, snakemake

    root = make_project(tmp_path / "project", registration={"warp_sweep": {"k1": [-0.1, -0.3], "tilt_deg": [5]}})
    plan = snakemake(root, "-n", "warp_sweep")
    assert plan.returncode == 0, plan.stderr
    assert re.search(r"\nwarp_sweep_case\s+2\n", plan.stdout) and re.search(r"\nwarp_sweep\s+1\n", plan.stdout)
    assert "results/evaluation/warp_sweep/k1_-0.30_tilt_5.parquet" in plan.stdout


def test_checkpoint_errors_are_thermal_pixels_against_a_hand_made_warp():
    """A warp of scale 2 (RGB pixels a thermal pixel) and the truth 2 RGB px to its right: 1 thermal px each;
    a checkpoint the warp leaves outside the RGB frame is missed (inf); one without truth is not counted."""
    from segfly.evaluate.alignment_scores import checkpoint_errors, within_table

    rows, cols = np.mgrid[0:32, 0:32].astype(np.float64)
    maps = (2 * cols + 1.0, 2 * rows + 3.0)
    true_px = np.stack([maps[0] + 2.0, maps[1]], axis=-1)
    maps[0][4, 4] = -10.0  # the first checkpoint (step 8: rows and columns 4, 12, 20, 28) left empty
    true_px[12, 12] = np.nan  # no truth there (the thermal ray hit nothing)
    errors = checkpoint_errors(maps, true_px, rgb_size=(64, 64))
    assert len(errors) == 15 and np.isinf(errors).sum() == 1
    assert np.allclose(errors[np.isfinite(errors)], 1.0)
    table = within_table({("depth", 40): [errors], ("depth", 50): [np.array([0.5, 4.0])]}).set_index("altitude")
    assert table.loc["40m", "within_1px"] == pytest.approx(14 / 15) and table.loc["40m", "checkpoints"] == 15
    assert table.loc["50m", ["within_1px", "within_3px", "within_5px"]].tolist() == [0.5, 0.5, 1.0]
    assert table.loc["combined", "checkpoints"] == 17 and table.loc["combined", "median_px"] == 1.0


def test_the_true_correspondence_carries_the_rgb_truth_onto_the_thermal_truth(tiny_survey, taxonomy):
    """Independent of every warp: the RGB truth labels sampled at each thermal pixel's true RGB pixel (true depth,
    poses and cameras) agree with the thermal truth labels wherever the correspondence exists."""
    import cv2

    from segfly.evaluate.alignment_scores import true_rgb_pixels
    from segfly.inputs.manifest import scene_manifest
    from segfly.inputs.survey import load_cameras
    from segfly.register.scene import twins
    from segfly.synth import truth

    frames = scene_manifest("tiny", tiny_survey, taxonomy, "test")
    pairs = twins(frames, truth.true_poses(tiny_survey), load_cameras(tiny_survey / "cameras.yaml"))
    thermal_id = next(iter(pairs))
    rgb_id = frames.set_index("frame_id").pair_id[thermal_id]
    px = true_rgb_pixels(tiny_survey, thermal_id, rgb_id, pairs[thermal_id]).astype(np.float32)
    known = np.isfinite(px).all(axis=-1)
    assert known.mean() > 0.8
    rgb_truth = truth.read_label(tiny_survey, rgb_id)
    carried = cv2.remap(
        rgb_truth, np.nan_to_num(px[..., 0], nan=-10), np.nan_to_num(px[..., 1], nan=-10), cv2.INTER_NEAREST
    )
    thermal_truth = truth.read_label(tiny_survey, thermal_id)
    assert (carried[known] == thermal_truth[known]).mean() > 0.95
