"""A classified point cloud as the label source: reading LAS/LAZ/PLY, class mapping, CRS to the survey's
world, ICP onto the survey cloud, and the refusals of bad input (each names the file and the numbers)."""

import logging
import re
import shutil

import laspy
import numpy as np
import pyproj
import pytest
import yaml
from support.real_data import BRIGHTON, needs_brighton

from segfly.base.camera import Similarity, axis_angle_to_matrix
from segfly.base.geodesy import EnuFrame
from segfly.geometry.cloud import read_ply, write_ply
from segfly.labels.classified import (
    ClassifiedCloudError,
    CloudSource,
    build_semantic_cloud,
    map_classes,
    place_classified,
    read_classified,
    survey_frame,
    to_world,
)

ORIGIN = EnuFrame(46.842607, -91.994560, 198.3)  # Brighton's survey origin (UTM zone 15N)
SURVEY_META = {
    "world_frame": {
        "type": "ENU",
        **{
            f"origin_{k}": v
            for k, v in (
                ("latitude_deg", ORIGIN.latitude),
                ("longitude_deg", ORIGIN.longitude),
                ("height_m", ORIGIN.height_m),
            )
        },
    }
}
BRIGHTON_CLASSES = {2: "dirt", 3: "vegetation", 6: "building"}


def write_las(path, xyz, codes, crs=None):
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = [0.001] * 3, np.floor(xyz.min(0))
    if crs:
        header.add_crs(pyproj.CRS(crs))
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz.T
    las.classification = np.asarray(codes, np.uint8)
    las.write(path)
    return path


def terrain(step=0.25, size=40.0, seed=0):
    """A surface with relief in every direction (slopes, a mound, boxes): ICP has something to hold on to."""
    g = np.arange(-size / 2, size / 2, step)
    x, y = np.meshgrid(g, g)
    z = 0.05 * x + 0.5 * np.sin(x / 3) * np.cos(y / 4) + 2 * np.exp(-((x - 5) ** 2 + (y + 4) ** 2) / 20)
    z += 3.0 * ((np.abs(x + 8) < 3) & (np.abs(y - 7) < 2))
    z += np.random.default_rng(seed).normal(0, 0.01, z.shape)
    return np.c_[x.ravel(), y.ravel(), z.ravel()]


def test_las_classes_map_to_the_taxonomy_and_unmapped_codes_are_named(tmp_path, taxonomy, caplog):
    xyz = np.array(
        [
            [10.0, 20.0, 1.0],
            [10.5, 20.0, 1.2],
            [11.0, 21.0, 3.5],
            [12.0, 22.0, 6.0],
            [9.0, 19.0, 0.9],
            [9.5, 19.5, 12.0],
        ]
    )
    path = write_las(tmp_path / "c.laz", xyz, [2, 2, 3, 6, 0, 7])
    cloud = read_classified(path)
    assert cloud.crs is None and list(cloud.codes) == [2, 2, 3, 6, 0, 7]
    np.testing.assert_allclose(cloud.xyz, xyz, atol=1e-3)
    with caplog.at_level(logging.WARNING):
        labels, unmapped = map_classes(cloud.codes, BRIGHTON_CLASSES, taxonomy, str(path))
    ids = [taxonomy.id_of(n) for n in ("dirt", "dirt", "vegetation", "building", "unlabeled", "unlabeled")]
    assert list(labels) == ids and labels.dtype == np.uint8
    assert unmapped == {0: 1, 7: 1}
    assert f"{path}: class codes not in the class table become unlabeled (0): 0: 1 points, 7: 1 points" in caplog.text
    with pytest.raises(
        ClassifiedCloudError,
        match=r"c\.laz: the class table maps code 2 to 'ground', which is not "
        r"a class of .*taxonomy\.yaml",
    ):
        map_classes(cloud.codes, {2: "ground"}, taxonomy, str(path))


def test_a_ply_label_property_is_read_and_a_ply_without_one_is_named(tmp_path):
    xyz = np.random.default_rng(1).uniform(0, 5, (20, 3))
    write_ply(tmp_path / "labelled.ply", xyz, label=np.arange(20) % 3)
    cloud = read_classified(tmp_path / "labelled.ply")
    assert list(cloud.codes) == list(np.arange(20) % 3) and cloud.crs is None
    write_ply(tmp_path / "plain.ply", xyz)
    with pytest.raises(ClassifiedCloudError, match=r"plain\.ply: PLY has no 'label' vertex property"):
        read_classified(tmp_path / "plain.ply")
    (tmp_path / "c.xyz").write_text("0 0 0\n")
    with pytest.raises(ClassifiedCloudError, match=r"c\.xyz: not a LAS, LAZ or PLY file"):
        read_classified(tmp_path / "c.xyz")
    with pytest.raises(ClassifiedCloudError, match=r"gone\.laz: classified cloud not found"):
        read_classified(tmp_path / "gone.laz")


def test_utm_points_land_where_grid_convergence_and_scale_factor_put_them(tmp_path):
    """Independent check: near the origin, ENU offsets are UTM grid offsets turned by the meridian
    convergence and divided by the point scale factor (both from PROJ's factors, not the transform),
    grown by (R + h) / R at the origin's height h above the ellipsoid."""
    utm = pyproj.Proj("EPSG:32615")
    e0, n0 = utm(ORIGIN.longitude, ORIGIN.latitude)
    factors = utm.get_factors(ORIGIN.longitude, ORIGIN.latitude)
    d = np.array([[0.0, 0.0, 0.0], [60.0, 0.0, 0.0], [0.0, -60.0, 5.0], [45.0, 40.0, -30.0]])
    offset = (e0 - 100.0, n0 - 200.0, 0.0)  # a cloud kept in local coordinates (Brighton's is)
    local = np.c_[d[:, 0] + 100.0, d[:, 1] + 200.0, ORIGIN.height_m + d[:, 2]]
    path = write_las(tmp_path / "utm.laz", local, [2] * len(d))
    world = to_world(read_classified(path), CloudSource(str(path), {}, crs="EPSG:32615", offset=offset), ORIGIN)
    gamma = np.radians(factors.meridian_convergence)  # east of the central meridian: grid north is east of true
    turn = np.array([[np.cos(gamma), np.sin(gamma)], [-np.sin(gamma), np.cos(gamma)]])  # by -gamma
    expected_en = d[:, :2] @ turn.T / factors.meridional_scale * (1 + ORIGIN.height_m / 6.37e6)
    np.testing.assert_allclose(world[:, :2], expected_en, atol=0.001)
    drop = np.hypot(*d[:, :2].T) ** 2 / (2 * 6.37e6)  # the ENU plane rises off the curved surface
    np.testing.assert_allclose(world[:, 2], d[:, 2] - drop, atol=0.005)
    # the header's CRS is used when config gives none, and gives the same points
    with_crs = write_las(
        tmp_path / "crs.laz", local + np.array([e0 - 100.0, n0 - 200.0, 0.0]), [2] * len(d), "EPSG:32615"
    )
    np.testing.assert_allclose(
        to_world(read_classified(with_crs), CloudSource(str(with_crs), {}), ORIGIN), world, atol=0.002
    )


def test_a_cloud_without_a_crs_is_refused_naming_the_file(tmp_path):
    path = write_las(tmp_path / "local.laz", np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]), [2, 2])
    with pytest.raises(
        ClassifiedCloudError,
        match=r"local\.laz: no CRS: the file's header has none and config "
        r"gives none; set its CRS \(e\.g\. crs: EPSG:32615",
    ):
        to_world(read_classified(path), CloudSource(str(path), {}), ORIGIN)
    with pytest.raises(
        ClassifiedCloudError,
        match=r"local\.laz: CRS EPSG:32615 given, but the survey keeps no "
        r"geodetic world frame",
    ):
        to_world(read_classified(path), CloudSource(str(path), {}, crs="EPSG:32615"), None)


def test_icp_recovers_a_known_offset_and_turn(tmp_path, taxonomy):
    survey = terrain()
    truth = Similarity(1.0, axis_angle_to_matrix(np.radians([0.0, 0.0, 0.8])), np.array([1.6, -1.1, 0.7]))
    classified = terrain(step=0.3, seed=1)[::2]  # sampled apart from the survey's points
    path = tmp_path / "classified.ply"
    moved = truth.apply(classified)  # the classified cloud sits off the survey by ``truth``
    write_ply(path, moved, label=np.full(len(moved), 2))
    xyz, labels, figures = place_classified(CloudSource(str(path), BRIGHTON_CLASSES, crs="world"), {}, survey, taxonomy)
    np.testing.assert_allclose(xyz, classified, atol=0.03)
    assert set(labels) == {taxonomy.id_of("dirt")}
    assert figures["icp_fitness"] > 0.95 and figures["icp_rmse_m"] < 0.15  # to voxelised nearest points
    assert abs(figures["rotation_deg"] - 0.8) < 0.05


def test_a_cloud_off_the_survey_is_refused_with_both_bounds_and_nothing_written(tmp_path, taxonomy):
    survey = terrain()
    path = tmp_path / "elsewhere.ply"
    write_ply(path, terrain(step=0.5) + [500.0, 0.0, 0.0], label=np.full(len(terrain(step=0.5)), 2))
    out = tmp_path / "semantic" / "semantic.ply"
    with pytest.raises(ClassifiedCloudError) as err:
        build_semantic_cloud(
            CloudSource(str(path), BRIGHTON_CLASSES, crs="world"),
            {},
            survey,
            taxonomy,
            out,
            tmp_path / "semantic" / "cloud_source",
            "s",
        )
    message = str(err.value)
    assert message.startswith(f"{path}: does not overlap the survey: 0.0% overlap of the two ground footprints")
    assert "it spans x 480.0..519.5 m, y -20.0..19.5 m, the survey cloud x -20.0..19.8 m, y -20.0..19.8 m" in message
    assert not out.exists() and not (tmp_path / "semantic").exists()


def test_an_icp_fit_that_fails_names_fitness_and_rmse(tmp_path, taxonomy):
    survey = terrain()
    rng = np.random.default_rng(3)
    scattered = terrain(step=0.5) + np.c_[np.zeros((len(terrain(step=0.5)), 2)), rng.normal(0, 1.5, len(terrain(0.5)))]
    path = tmp_path / "noisy.ply"
    write_ply(path, scattered, label=np.full(len(scattered), 2))
    out = tmp_path / "semantic.ply"
    with pytest.raises(
        ClassifiedCloudError,
        match=r"noisy\.ply: ICP against the survey cloud failed: fitness "
        r"0\.\d{3} < 0\.6 \(too little overlap\); inlier RMSE 0\.\d{3} m > "
        r"0\.35 m",
    ):
        build_semantic_cloud(
            CloudSource(str(path), BRIGHTON_CLASSES, crs="world"), {}, survey, taxonomy, out, tmp_path / "report", "s"
        )
    assert not out.exists()


@pytest.mark.slow
@needs_brighton
def test_brighton_classified_cloud_renders_reference_labels_into_all_18_views(tmp_path, taxonomy):
    """Brighton's classified cloud (no CRS in its header: UTM 15N less a local offset) placed by ICP on
    OpenDroneMap's cloud of the flight (UTM 15N in its header) in the survey's ENU frame, and rendered into
    every frame with the recorded GPS/gimbal poses (at a quarter of the 4000x2250 frames, for time)."""

    from segfly.base.io import read_image
    from segfly.inputs.dji.ingest import ingest_folder
    from segfly.inputs.manifest import frame_poses
    from segfly.inputs.survey import load_cameras, load_poses
    from segfly.render.frames import render_frames
    from segfly.render.semantic import RenderSettings

    shutil.copytree(BRIGHTON / "images", tmp_path / "dji")
    shutil.copy(BRIGHTON / "classified" / "brighton_small.laz", tmp_path / "classified.laz")
    shutil.copy(BRIGHTON / "model.laz", tmp_path / "model.laz")
    ingest_folder(tmp_path / "dji", tmp_path / "survey", "brighton")
    meta = yaml.safe_load((tmp_path / "survey" / "survey.yaml").read_text())
    odm = read_classified(tmp_path / "model.laz")
    assert odm.crs.to_epsg() == 32615
    survey_xyz = to_world(odm, CloudSource(str(odm.path), {}), survey_frame(meta))
    source = CloudSource(
        str(tmp_path / "classified.laz"), BRIGHTON_CLASSES, crs="EPSG:32615", offset=(576704.5, 5188169.3, 0.0)
    )
    figures = build_semantic_cloud(
        source, meta, survey_xyz, taxonomy, tmp_path / "semantic.ply", tmp_path / "cloud_source", "brighton"
    )
    assert figures["icp_fitness"] > 0.95 and figures["icp_rmse_m"] < 0.2 and figures["shift_m"] < 2.0, figures
    assert figures["unmapped_codes"] == "0: 2791" and figures["points_dirt"] == 383325
    cloud = read_ply(tmp_path / "semantic.ply")
    frames = load_poses(tmp_path / "survey" / "poses.csv")
    cameras = {k: c.scaled(0.25) for k, c in load_cameras(tmp_path / "survey" / "cameras.yaml").items()}
    coverage = render_frames(
        cloud["xyz"],
        cloud["label"],
        frames,
        frame_poses(frames),
        cameras,
        RenderSettings.for_modality("rgb", 1000),
        taxonomy,
        tmp_path / "reference",
    )
    assert len(coverage) == 18 and (coverage.labelled_fraction > 0.1).all(), coverage
    counts = sum(
        np.bincount(read_image(tmp_path / "reference" / f"{f}.png", grayscale=True).ravel(), minlength=256)
        for f in frames.frame_id
    )
    share = counts / counts[1:].sum()
    assert share[taxonomy.id_of("dirt")] > 0.9, share
    assert 0.005 < share[taxonomy.id_of("vegetation")] < 0.08 and 0.001 < share[taxonomy.id_of("building")] < 0.02


def _plan(tmp_path, sheet, semantic):
    from support.projects import make_project, snakemake

    root = make_project(tmp_path / "project", sheet, semantic=semantic)
    (root / "cloud.ply").write_text("")
    return root, snakemake(root, "-n", "all")


def test_the_workflow_renders_a_classified_cloud_in_place_of_lifting(tmp_path):
    from support.projects import SHEET

    sheet = "\n".join(SHEET.splitlines()[:2]) + "\n"  # tiny_rgb alone
    _, plan = _plan(tmp_path, sheet, {"source": "cloud", "clouds": {"tiny_rgb": {"path": "cloud.ply", "crs": "world"}}})
    assert plan.returncode == 0, plan.stderr
    assert re.search(r"classified_cloud\s+1\n", plan.stdout) and "lift_labels" not in plan.stdout, plan.stdout
    render = next(j for j in plan.stdout.split("\nrule ") if j.startswith("render_labels:"))
    assert "results/tiny_rgb/classified/semantic.ply" in render


def test_a_classified_cloud_can_stand_in_for_a_real_scenes_manual_labels(tmp_path, tiny_survey):
    from support.projects import make_project, snakemake

    root = make_project(
        tmp_path / "project",
        "scene\tsurvey\tsplit\nfield\tfield_survey\ttest\n",
        semantic={"clouds": {"field": {"path": "cloud.ply", "crs": "world", "manual_labels": True}}},
    )
    (root / "cloud.ply").write_text("")
    shutil.copytree(tiny_survey, root / "field_survey", ignore=shutil.ignore_patterns("truth"))
    ingested = snakemake(root, "-j1", "results/field/frames.parquet")  # the manifest says what the scene builds
    assert ingested.returncode == 0, ingested.stderr
    plan = snakemake(root, "-n", "all")
    assert plan.returncode == 0, plan.stderr
    assert re.search(r"classified_labels\s+1\n", plan.stdout) and re.search(r"lift_labels\s+1\n", plan.stdout)
    accept = next(j for j in plan.stdout.split("\nrule ") if j.startswith("accept_labels:"))
    assert "results/field/classified/labels" in accept


def test_contradictory_classified_cloud_settings_stop_before_any_job(tmp_path):
    from support.projects import SHEET

    semantic = {
        "source": "cloud",
        "clouds": {"tiny_rgb": {"path": "cloud.ply", "manual_labels": True}, "nowhere": {"path": "cloud.ply"}},
    }
    _, plan = _plan(tmp_path, SHEET, semantic)
    said = plan.stdout + plan.stderr
    assert plan.returncode != 0 and "Building DAG" not in said, said
    assert "semantic.clouds.tiny_rgb: manual_labels is for lifting, but semantic.source is cloud (no lifting)" in said
    assert "semantic.clouds.nowhere: no scene nowhere in config/scenes.tsv" in said


def test_another_scenes_cloud_goes_through_wgs84_into_this_survey(tmp_path, taxonomy):
    """An RGB flight's semantic cloud in its own ENU frame, placed on a thermal flight's survey 300 m east."""
    other = EnuFrame(ORIGIN.latitude, ORIGIN.longitude, ORIGIN.height_m)
    here = EnuFrame(*other.to_geodetic(np.array([300.0, 0.0, 0.0])))
    xyz = terrain()
    write_ply(tmp_path / "semantic.ply", xyz, label=np.full(len(xyz), taxonomy.id_of("dirt"), np.uint8))
    source = CloudSource(str(tmp_path / "semantic.ply"), {taxonomy.id_of("dirt"): "dirt"}, scene="site_rgb")
    world = to_world(read_classified(source.path), source, here, other)
    np.testing.assert_allclose(world[:, :2], xyz[:, :2] - [300.0, 0.0], atol=0.05)  # 300 m west of here
    survey = world + [0.8, -0.5, 0.2]  # this survey's own cloud, the georeference a metre off
    placed, labels, _ = place_classified(
        source, {"world_frame": here.to_dict()}, survey, taxonomy, {"world_frame": other.to_dict()}
    )
    assert np.median(np.linalg.norm(placed - survey, axis=1)) < 0.05 and set(labels) == {taxonomy.id_of("dirt")}
    with pytest.raises(ClassifiedCloudError, match="scene site_rgb keeps no geodetic world frame"):
        place_classified(source, {"world_frame": here.to_dict()}, survey, taxonomy, {})
