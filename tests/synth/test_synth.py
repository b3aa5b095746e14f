"""The synthetic survey: determinism, geometric consistency with the camera model, realism of poses."""

import hashlib
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
import yaml
from conftest import tiny_config

from segfly.base.camera import Camera, Pose, project
from segfly.inputs.survey import load_cameras, load_poses, pose_of
from segfly.synth import generate as generate_module
from segfly.synth import generate_survey, truth
from segfly.synth.check import reproject_depth
from segfly.synth.flight import lawnmower, nadir_rotation
from segfly.synth.generate import SynthConfig
from segfly.synth.render import Renderer
from segfly.synth.world import generate_world


def survey_world(survey: Path, taxonomy):
    """Regenerate the world of a synthetic survey from the settings in its survey.yaml (truth side)."""
    cfg = SynthConfig.from_dict(yaml.safe_load((survey / "survey.yaml").read_text())["source"]["config"])
    return generate_world(cfg.seed, taxonomy, cfg.size_m, cfg.ground_margin())


def tree_digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_world_is_deterministic_for_a_seed(taxonomy):
    a = generate_world(11, taxonomy, size=40, margin=20)
    b = generate_world(11, taxonomy, size=40, margin=20)
    c = generate_world(12, taxonomy, size=40, margin=20)
    for name in ("object_vertices", "object_classes", "terrain_vertices"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.layout.data, b.layout.data)
    np.testing.assert_array_equal(a.texture.data, b.texture.data)
    assert not np.array_equal(a.layout.data, c.layout.data)


def test_world_has_every_class_of_the_taxonomy(taxonomy):
    world = generate_world(3, taxonomy)  # the default 150 m world
    present = set(np.unique(world.layout.data)) | set(np.unique(world.object_classes))
    expected = {c.id for c in taxonomy.classes} - {taxonomy.unlabeled_id}
    assert present == expected


@pytest.mark.slow  # a whole survey generated again (make test-fast leaves it out)
def test_survey_is_deterministic_and_an_interrupted_generation_resumes(tiny_survey, taxonomy, tmp_path, monkeypatch):
    """Interrupted after 10 frames, generation resumes with the frames left; the survey is byte for byte the
    session's tiny_survey, generated uninterrupted with 2 workers (this one: 1): the same seed makes the same
    survey, whatever the workers and interruptions."""
    real, calls = generate_module._render_task, []

    def failing(task):
        if len(calls) == 10:
            raise KeyboardInterrupt("simulated interruption")
        calls.append(task.frame_id)
        return real(task)

    monkeypatch.setattr(generate_module, "_render_task", failing)
    out = tmp_path / "resumed"
    with pytest.raises(KeyboardInterrupt):
        generate_survey(out, "tiny", tiny_config(), taxonomy, workers=1)
    assert not out.exists()  # no half-written survey
    staging = tmp_path / ".resumed.partial"
    assert len(list(staging.rglob("*.jpg"))) + len(list(staging.rglob("images/thermal/*/*.png"))) == 10

    rendered = []
    monkeypatch.setattr(generate_module, "_render_task", lambda task: rendered.append(task) or real(task))
    generate_survey(out, "tiny", tiny_config(), taxonomy, workers=1)
    assert len(rendered) == len(load_poses(tiny_survey / "poses.csv")) - 10
    assert tree_digest(out) == tree_digest(tiny_survey)
    assert not staging.exists()


def test_true_depth_reprojects_between_views(tiny_survey, taxonomy):
    """A point from view A's true depth, seen by view B, comes back to its pixel in A (< 0.5 px)."""
    renderer = Renderer(survey_world(tiny_survey, taxonomy), taxonomy)
    cameras = load_cameras(tiny_survey / "cameras.yaml")
    poses = truth.true_poses(tiny_survey)
    table = truth.true_pose_table(tiny_survey)
    for modality in ("rgb", "thermal"):
        frames = table[table.modality == modality].sort_values("timestamp_s")
        a, b = frames.iloc[3], frames.iloc[4]
        cam = cameras[a.camera_id]
        uv_a, points, uv_b, _ = reproject_depth(
            truth.read_depth(tiny_survey, a.frame_id), poses[a.frame_id], poses[b.frame_id], cam, cam, stride=3
        )
        inside = cam.contains(uv_b)
        # Cast view B's rays through the exact (sub-pixel) positions and find what B sees there.
        pose_b = poses[b.frame_id]
        xy = cam.pixels_to_normalized(uv_b[inside])
        dirs = np.c_[xy, np.ones(len(xy))] @ pose_b.R
        rays = np.c_[np.broadcast_to(pose_b.center, dirs.shape), dirs].astype(np.float32)
        s = renderer.scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        seen_by_b = pose_b.center + s[:, None] * dirs
        visible = np.linalg.norm(seen_by_b - points[inside], axis=1) < 0.05
        assert visible.mean() > 0.8, modality
        uv_back, _ = project(seen_by_b[visible], poses[a.frame_id], cam)
        error = np.linalg.norm(uv_back - uv_a[inside][visible], axis=1)
        assert np.median(error) < 0.05 and np.percentile(error, 99) < 0.5, (modality, np.percentile(error, [50, 99]))


def test_labels_and_depth_match_images(tiny_survey, taxonomy):
    cameras = load_cameras(tiny_survey / "cameras.yaml")
    for row in load_poses(tiny_survey / "poses.csv").itertuples(index=False):
        label = truth.read_label(tiny_survey, row.frame_id)
        depth = truth.read_depth(tiny_survey, row.frame_id)
        cam = cameras[row.camera_id]
        assert label.shape == depth.shape == (cam.height, cam.width)
        assert taxonomy.invalid_ids(label) == []
        assert (depth > 0).all()  # the margin keeps every ray on the ground
        assert 25 < np.median(depth) < 55


def test_recorded_poses_err_like_real_ones(tiny_survey):
    recorded = load_poses(tiny_survey / "poses.csv")
    true = truth.true_poses(tiny_survey)
    cfg = tiny_config()
    errors = {m: [] for m in ("rgb", "thermal")}
    for row in recorded.itertuples(index=False):
        errors[row.modality].append(np.linalg.norm(pose_of(row).center - true[row.frame_id].center))
    # RGB: GNSS/RTK noise of centimetres. Thermal: the time offset at survey speed, metres off.
    assert np.median(errors["rgb"]) < 0.1
    drift = cfg.speed_mps * cfg.thermal_time_offset_s
    assert np.min(errors["thermal"]) > 0.8 * drift and np.median(errors["thermal"]) > 1.0
    pairs = recorded.set_index("frame_id").pair_id
    assert all(pairs[pairs[f]] == f for f in pairs.index)  # RGB <-> thermal twins point at each other


def test_lawnmower_overlap_and_camera_orientation():
    cam = Camera(1000, 750, 760.0, 760.0, 499.5, 374.5)
    plan = lawnmower(150.0, 30.0, cam, 0.8, 0.7, speed=5.0)
    along = 30.0 * 750 / 760
    line0 = [w for w in plan if w.line == 0]
    step = np.linalg.norm(line0[1].position - line0[0].position)
    assert step <= (1 - 0.8) * along + 1e-9
    lines = sorted({w.position[1] for w in plan})
    assert np.diff(lines).max() <= (1 - 0.7) * 30.0 * 1000 / 760 + 1e-9
    assert lines[0] == 0.0 and lines[-1] == 150.0
    # Heading +x, nadir: a point ahead is in the upper half, a point to the right in the right half.
    pose = Pose.from_center(nadir_rotation(0.0), [0, 0, 30])
    (u_ahead, v_ahead), (u_right, v_right) = project(np.array([[5.0, 0, 0], [0, -5.0, 0]]), pose, cam)[0]
    assert v_ahead < cam.cy and abs(u_ahead - cam.cx) < 1e-9
    assert u_right > cam.cx and abs(v_right - cam.cy) < 1e-9
    # Tilted forward by 20 degrees: the nadir point moves to the lower half of the image.
    tilted = Pose.from_center(nadir_rotation(0.0, 20.0), [0, 0, 30])
    ((_, v_nadir),) = project(np.array([[0.0, 0, 0]]), tilted, cam)[0]
    assert v_nadir > cam.cy


def test_consumer_gnss_drifts_jitters_and_turns_the_heading():
    """gnss: consumer records what a drone without RTK does: a bias of metres that changes slowly over
    the flight (neighbouring frames nearly share it), jitter on top, and a heading error of degrees;
    survey.yaml states it (no RTK). The rtk setting's recorded poses do not change."""
    from segfly.synth.generate import plan_frames

    flat = lambda x, y: np.zeros_like(x)  # noqa: E731
    settings = dict(size_m=80.0, altitudes_m=[40], seed=3)
    _, rtk, true = plan_frames(generate_module.SynthConfig(**settings), flat)
    _, consumer, _ = plan_frames(generate_module.SynthConfig(**settings, gnss="consumer"), flat)
    _, rtk_again, _ = plan_frames(generate_module.SynthConfig(**settings, gnss_bias_m=9.0), flat)
    assert all(np.allclose(a["pose"].t, b["pose"].t) for a, b in zip(rtk, rtk_again))
    offsets = np.array([c["pose"].center - t["pose"].center for c, t in zip(consumer, true)])
    cfg = generate_module.SynthConfig(**settings, gnss="consumer")
    assert 0.7 * cfg.gnss_bias_m < np.median(np.linalg.norm(offsets[:, :2], axis=1)) < 2.5 * cfg.gnss_bias_m
    step = np.linalg.norm(np.diff(offsets, axis=0), axis=1)  # frame to frame: jitter, not the bias
    assert np.median(step) < 3 * cfg.gnss_jitter_m
    yaw = [np.degrees(np.arctan2(*(t["pose"].R.T @ c["pose"].R)[[1, 0], 0])) for c, t in zip(consumer, true)]
    assert 0.5 * cfg.heading_error_deg < np.std(yaw) < 2.5 * cfg.heading_error_deg
    assert cfg.pose_accuracy() == {"source": "gnss", "position_m": pytest.approx(1.53, abs=0.01), "attitude_deg": 1.5}
    assert generate_module.SynthConfig().pose_accuracy()["source"] == "rtk"
    with pytest.raises(ValueError, match="gnss: 'dgps' is not rtk or consumer"):
        generate_module.SynthConfig.from_dict({"gnss": "dgps"})
