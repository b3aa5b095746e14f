"""Nothing of the user's is lost, nothing is written outside the project, and bad input is refused by name before
any job: each way a careless or unlucky user could lose a file or meet a traceback, tried as they would."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import REPO, TEST_CONFIG, folder_state, tiny_config
from PIL.TiffImagePlugin import IFDRational
from support.dji_shots import plain_jpeg, table_shot
from support.surveys import edit_poses

from segfly.base.camera import Camera
from segfly.base.config import ConfigError
from segfly.base.io import DiskFullError, write_image, write_npy
from segfly.base.names import name_problem, safe_name
from segfly.cli import main
from segfly.inputs.dji.ingest import ingest_folder
from segfly.inputs.dji.write import exif_bytes, r_jpeg, shot_jpeg, xmp_bytes
from segfly.inputs.survey import SurveyError, load_poses, validate_survey
from segfly.project.ownership import overlap_problems, owned_folders, user_paths
from segfly.project.scenes import read_scene_sheet
from segfly.synth import SynthConfig, generate_survey

TAXONOMY = str(REPO / "config" / "taxonomy.yaml")
SCENES_SCHEMA = REPO / "workflow" / "schemas" / "scenes.schema.yaml"
SNAKEMAKE = [sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile")]


def _refused(capsys, argv, *message) -> str:
    assert main(["--taxonomy", TAXONOMY, *argv]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and all(m in err for m in message), err
    return err


def _sheet(tmp_path, text: str):
    path = tmp_path / "scenes.tsv"
    path.write_text(text)
    return read_scene_sheet(path, SCENES_SCHEMA, "resources/surveys")


# ---- 1. a user folder inside a rule's output is refused at start-up, by name


def test_a_folder_inside_what_the_workflow_writes_is_named(tmp_path):
    sheet = _sheet(
        tmp_path,
        "scene\tsurvey\tdji\tsynthetic\tsplit\n"
        "my\t\tresources/surveys/my/photos\t\ttrain\n"
        "same\t\tresources/surveys/same\t\ttrain\n"
        "synth\t\t\trgb\ttrain\n"
        "own\tresources/surveys/own\t\t\ttrain\n"  # a real survey there is the user's: allowed
        "under\tresults/my_survey\t\t\ttrain\n"
        "above\t.\t\t\ttrain\n",
    )
    config = {
        "taxonomy": "config/taxonomy.yaml",
        "semantic": {"clouds": {"own": {"path": "resources/surveys/synth/c.laz"}}},
    }
    problems = overlap_problems(user_paths(sheet, config), owned_folders(sheet, "resources/surveys", "resources/dji"))
    assert problems == [
        "scene sheet, scene my, dji: resources/surveys/my/photos lies inside resources/surveys/my, the survey the "
        "workflow writes for scene my: Snakemake deletes that folder before it rewrites it; move your files to a "
        "folder outside resources/surveys/my and name that one (nothing was run)",
        "scene sheet, scene same, dji: resources/surveys/same is resources/surveys/same, the survey the workflow "
        "writes for scene same: Snakemake deletes that folder before it rewrites it; move your files to a folder "
        "outside resources/surveys/same and name that one (nothing was run)",
        "scene sheet, scene under, survey: results/my_survey lies inside results, the workflow's outputs: Snakemake "
        "deletes that folder before it rewrites it; move your files to a folder outside results and name that one "
        "(nothing was run)",
        "scene sheet, scene above, survey: . holds results, the workflow's outputs: the workflow would write into your "
        "folder; move your files to a folder outside results and name that one (nothing was run)",
        "semantic.clouds.own.path: resources/surveys/synth/c.laz lies inside resources/surveys/synth, the survey the "
        "workflow writes for scene synth: Snakemake deletes that folder before it rewrites it; move your files to a "
        "folder outside resources/surveys/synth and name that one (nothing was run)",
    ]


def test_a_link_into_an_output_folder_counts_as_inside(tmp_path):
    (tmp_path / "results" / "photos").mkdir(parents=True)
    (tmp_path / "photos").symlink_to(tmp_path / "results" / "photos")
    problems = overlap_problems({"dji": "photos"}, {"results": "the workflow's outputs"}, tmp_path)
    assert len(problems) == 1 and problems[0].startswith("dji: photos lies inside results")


@pytest.mark.slow
def test_the_workflow_refuses_a_dji_folder_it_would_delete_and_keeps_the_photos(tmp_path):
    import shutil

    shutil.copytree(TEST_CONFIG, tmp_path / "config")
    photos = tmp_path / "resources" / "surveys" / "my" / "photos"
    photos.mkdir(parents=True)
    (photos / "DJI_0001.JPG").write_bytes(b"a photo")
    (tmp_path / "config" / "scenes.tsv").write_text("scene\tdji\tsplit\nmy\tresources/surveys/my/photos\ttrain\n")
    before = folder_state(tmp_path / "resources")
    for args in (["-n"], ["-j1", "all"]):
        run = subprocess.run([*SNAKEMAKE, "--directory", str(tmp_path), *args], capture_output=True, text=True)
        said = run.stdout + run.stderr
        assert run.returncode == 1
        assert "scene sheet, scene my, dji: resources/surveys/my/photos lies inside resources/surveys/my" in said
    assert folder_state(tmp_path / "resources") == before


# ---- 2. segfly synth never empties a folder it did not write


SMALL = ["--workers", "1", "--set", "size_m=20", "--set", "altitudes_m=[50]", "--set"]
SMALL += ["rgb_camera={width: 96, height: 72, fx: 73, fy: 73, cx: 47.5, cy: 35.5}"]


def test_synth_refuses_a_folder_of_other_files_and_replaces_its_own_output(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    _refused(capsys, ["synth", str(out), *SMALL], f"{out}: already holds what segfly synth did not write (notes.txt)")
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]

    survey = tmp_path / "survey"
    assert main(["--taxonomy", TAXONOMY, "synth", str(survey), *SMALL]) == 0
    assert main(["--taxonomy", TAXONOMY, "synth", str(survey), "--seed", "2", *SMALL]) == 0  # its own: replaced
    (survey / "labels").mkdir()
    _refused(
        capsys, ["synth", str(survey), *SMALL], f"{survey}: already holds what segfly synth did not write (labels)"
    )
    assert main(["--taxonomy", TAXONOMY, "synth", str(out), "--force", *SMALL]) == 0
    assert not (out / "notes.txt").exists() and len(load_poses(out / "poses.csv")) > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "survey"]  # no build folder left


# ---- 3. and 4. no command writes onto its inputs, nor a log over a file


def test_ingest_never_writes_into_the_survey_it_reads(tiny_survey, tmp_path, capsys):
    import shutil

    survey = shutil.copytree(tiny_survey, tmp_path / "survey")
    before = folder_state(survey)
    for target in (survey / "poses.csv", survey / "labels" / "x.parquet", survey):
        _refused(capsys, ["ingest", str(survey), "-o", str(target)], f"{target}: ", "segfly never writes onto")
    _refused(capsys, ["--log", str(survey / "poses.csv"), "ingest", str(survey)], "lies inside the input")
    assert folder_state(survey) == before


def test_a_log_goes_to_a_new_file_or_is_appended_to_a_log(tmp_path, capsys):
    table = tmp_path / "poses.csv"
    table.write_text("frame_id,modality\n")
    _refused(capsys, ["--log", str(table), "synth", str(tmp_path / "s"), "--set", "size_m=-5"], "is not a segfly log")
    assert table.read_text() == "frame_id,modality\n"
    log = tmp_path / "run.log"
    for _ in range(2):
        assert main(["--taxonomy", TAXONOMY, "--log", str(log), "synth", str(tmp_path / "s"), *SMALL]) == 0
    assert log.read_text().count("wrote ") == 2  # the second run appended


# ---- 5. names that become paths


@pytest.mark.parametrize(
    "column, value, message",
    [
        ("frame_id", "../../../../outside/rgb_0001", "frame_id '../../../../outside/rgb_0001' is not a safe name"),
        ("frame_id", "a b", "frame_id 'a b' is not a safe name"),
        ("pair_id", "no_such_frame", "pair_id 'no_such_frame' names no frame of poses.csv"),
    ],
)
def test_a_frame_id_with_path_parts_or_a_dangling_pair_is_refused(survey_copy, column, value, message):
    poses = pd.read_csv(survey_copy / "poses.csv", dtype=str)
    poses.loc[0, column] = value
    poses.to_csv(survey_copy / "poses.csv", index=False)
    with pytest.raises(SurveyError, match="poses.csv line 2") as err:
        validate_survey(survey_copy, _taxonomy())
    assert message in str(err.value)


def test_safe_names():
    assert name_problem("rgb_40m_0001", "frame_id") is None and name_problem("DJI_0001.v2+x", "frame_id") is None
    for bad in ("..", "../a", "a/b", ".hidden", "", "x" * 201, None):
        assert name_problem(bad, "frame_id") is not None
    assert safe_name("DJI_0001 (1)") == "DJI_0001_1_" and safe_name("Zenmuse XT2") == "Zenmuse_XT2"
    assert name_problem(safe_name("../../etc/passwd"), "frame_id") is None


def _taxonomy():
    from segfly.base.taxonomy import Taxonomy

    return Taxonomy.load(TAXONOMY)


# ---- 6. and 11. settings that would fill memory or make no sense, refused at start-up


@pytest.mark.parametrize(
    "settings, message",
    [
        ({"size_m": 1.0e9}, "size_m: 1e+09 must be <= 20000"),
        ({"size_m": float("nan")}, "size_m: nan is not a finite number"),
        ({"size_m": -5}, "size_m: -5 must be > 0"),
        ({"altitudes_m": "forty"}, "altitudes_m: 'forty' must be a list of one or more altitudes"),
        ({"altitudes_m": [0.01]}, "the flight plan has 2,888,152,002 frames"),
        ({"rgb_camera": {"width": 100, "height": 80, "fx": 90, "fy": 90, "cx": -1e9, "cy": 40}}, "cx -1000000000.0"),
        ({"gnss": "gps"}, "gnss: 'gps' is not rtk or consumer"),
        ({"size_mm": 40}, "unknown synthetic survey settings: ['size_mm']"),
    ],
)
def test_synthetic_settings_are_checked_before_anything_is_planned(settings, message):
    with pytest.raises(ConfigError) as err:
        SynthConfig.from_dict(settings)
    assert message in str(err.value)


def test_synth_on_the_command_line_names_a_bad_setting_without_a_traceback(tmp_path, capsys):
    _refused(capsys, ["synth", str(tmp_path / "s"), "--set", "size_m=-5"], "size_m: -5 must be > 0")
    _refused(capsys, ["synth", str(tmp_path / "s"), "--set", "size_m=nan"], "size_m: 'nan' is not a finite number")
    _refused(capsys, ["synth", str(tmp_path / "s"), "--set", "altitudes_m=forty"], "altitudes_m: 'forty' must be")
    _refused(capsys, ["synth", str(tmp_path / "s"), "--set", "size_m"], "--set size_m: give KEY=VALUE")
    config = tmp_path / "config.yaml"
    config.write_text("synthetic: !!python/object:os.system [ls]\n")
    _refused(capsys, ["synth", str(tmp_path / "s"), "--config", str(config)], f"{config}: not valid YAML at line 1")
    assert not (tmp_path / "s").exists()


def _project(tmp_path, sheet: str, config_edit=None) -> Path:
    import shutil

    import yaml

    shutil.copytree(TEST_CONFIG, tmp_path / "config")
    (tmp_path / "config" / "scenes.tsv").write_text(sheet)
    if config_edit:
        config = yaml.safe_load((tmp_path / "config" / "config.yaml").read_text())
        config_edit(config)
        (tmp_path / "config" / "config.yaml").write_text(yaml.safe_dump(config))
    return tmp_path


@pytest.mark.slow
@pytest.mark.parametrize(
    "sheet, edit, message",
    [
        ("scene\tsynthetic\tsplit\n", None, "config/scenes.tsv: the scene sheet has a header but no scene rows"),
        (
            "scene\tsynthetic\tsplit\ntiny_rgbt\trgb\ttrain\n",
            lambda c: c.update(taxonomy="config/missing.yaml"),
            "taxonomy: config/missing.yaml: cannot read taxonomy",
        ),
        (
            "scene\tsynthetic\tsplit\ntiny_rgbt\trgb\ttrain\n",
            lambda c: c["synthetic"].update(size_m=1.0e9),
            "synthetic.size_m: 1000000000.0 is greater than the maximum of 20000",
        ),
        (
            "scene\tsynthetic\tsplit\ntiny_rgbt\trgb\ttrain\n",
            lambda c: c["synthetic"].update(size_m=float("nan")),
            "synthetic.size_m: nan is not a finite number",
        ),
        (
            "scene\tsynthetic\tsplit\ntiny_rgbt\trgb\ttrain\n",
            lambda c: c["synthetic"].update(altitudes_m=[0.01]),
            "synthetic scene tiny_rgbt: synthetic survey settings: the flight plan has",
        ),
        (
            "scene\tdji\tsplit\nmy\tresources/surveys/my\ttrain\n",
            None,
            "scene sheet, scene my, dji: resources/surveys/my is resources/surveys/my",
        ),
    ],
)
def test_a_dry_run_refuses_what_the_jobs_would_fail_on(tmp_path, sheet, edit, message):
    """Each stops Snakemake at start-up, before any job, with the problem named."""
    root = _project(tmp_path, sheet, edit)
    run = subprocess.run([*SNAKEMAKE, "--directory", str(root), "-n"], capture_output=True, text=True, timeout=120)
    said = run.stdout + run.stderr
    assert run.returncode == 1 and message in said, said[-2000:]
    assert "Traceback" not in said and not (root / "results").exists()


@pytest.mark.slow
def test_overrides_of_a_scene_the_sheet_lacks_are_said_not_silently_dropped(tmp_path):
    root = _project(tmp_path, "scene\tsynthetic\tsplit\ntiny_rgbx\trgb\ttrain\n")
    run = subprocess.run([*SNAKEMAKE, "--directory", str(root), "-n"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert (
        "synthetic.scenes.tiny_rgbt: no synthetic scene tiny_rgbt in config/scenes.tsv, so these overrides are not "
        "used (did you mean tiny_rgbx?)"
    ) in run.stdout + run.stderr


# ---- 7. DJI metadata that is no number


CAMERA = Camera(64, 48, 60.0, 60.0, 31.5, 23.5, id="rgb")


def _shot(**changes):
    return table_shot("FC3582", "rgb", CAMERA, **changes)


def _jpeg() -> bytes:
    return plain_jpeg(64, 48)


def test_an_image_whose_metadata_is_no_number_is_skipped_by_name_and_never_picks_the_origin(tmp_path):
    from segfly.inputs.dji import write

    folder = tmp_path / "dji"
    folder.mkdir()
    (folder / "DJI_0001.JPG").write_bytes(shot_jpeg(_jpeg(), _shot(gimbal_deg=(10.0, float("nan"), 0.0))))
    (folder / "DJI_0002.JPG").write_bytes(shot_jpeg(_jpeg(), _shot(relative_altitude_m=float("inf"))))
    shot = _shot()  # its latitude's degrees 0/0, as a damaged GPS tag reads
    original = write._dms
    write._dms = lambda value: (IFDRational(0, 0), IFDRational(0, 1), IFDRational(0, 1))
    try:
        zero_gps = exif_bytes(shot)
    finally:
        write._dms = original
    (folder / "DJI_0003.JPG").write_bytes(write.with_metadata(_jpeg(), zero_gps, xmp_bytes(shot)))
    for k in (4, 5):
        (folder / f"DJI_000{k} (copy).JPG").write_bytes(shot_jpeg(_jpeg(), _shot(latitude=50.8 + k * 1e-5)))
    report = ingest_folder(folder, tmp_path / "survey", "s")
    problems = dict(zip(report.file.map(lambda f: Path(f).name), report.problem))
    assert problems["DJI_0001.JPG"].startswith("DJI XMP GimbalPitchDegree='+nan' is not a finite angle")
    assert problems["DJI_0002.JPG"].startswith("DJI XMP RelativeAltitude='+inf' is not a finite angle or altitude")
    assert problems["DJI_0003.JPG"].startswith("EXIF GPS latitude nan is not a position")
    poses = load_poses(tmp_path / "survey" / "poses.csv")
    assert list(poses.frame_id) == ["DJI_0004_copy_", "DJI_0005_copy_"]  # safe ids of the names with a space
    assert np.isfinite(poses[["tx", "ty", "tz"]].to_numpy()).all()
    validate_survey(tmp_path / "survey", _taxonomy())


# ---- 8. an install the user cannot write


def test_segfly_runs_from_a_read_only_install_without_a_writable_cache(tmp_path):
    import shutil

    mount = tmp_path / "ro"
    mount.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", str(mount)], capture_output=True).returncode:
        pytest.skip("mounting a read-only tmpfs needs root (CAP_SYS_ADMIN)")
    try:
        shutil.copytree(REPO / "src" / "segfly", mount / "segfly", ignore=shutil.ignore_patterns("__pycache__"))
        subprocess.run(["mount", "-o", "remount,ro", str(mount)], check=True)
        env = {"PATH": "/usr/bin:/bin", "HOME": str(mount), "XDG_CACHE_HOME": str(mount / "cache")}
        env.update(PYTHONPATH=str(mount), PYTHONDONTWRITEBYTECODE="1")
        code = "import segfly.cli, segfly.base.jit; segfly.cli.build_parser(); print('cache', segfly.base.jit.CACHE)"
        run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path)
        assert run.returncode == 0 and run.stdout.strip() == "cache False", run.stderr[-1500:]
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)


# ---- 9. an output damaged after it was written is found and rebuilt


def test_damaged_outputs_are_found_by_their_format(tmp_path):
    from segfly.base.io import write_label, write_npz, write_parquet
    from segfly.geometry.cloud import write_ply
    from segfly.project.integrity import damage, find_damaged

    write_ply(tmp_path / "c.ply", np.random.default_rng(0).normal(size=(500, 3)))
    write_parquet(tmp_path / "t.parquet", pd.DataFrame({"a": np.arange(1000)}))
    write_npy(tmp_path / "d.npy", np.zeros((40, 30), np.float32))
    write_npz(tmp_path / "v.npz", a=np.arange(500))
    write_label(tmp_path / "l.png", np.zeros((30, 40), np.uint8))
    write_image(tmp_path / "i.jpg", np.zeros((30, 40, 3), np.uint8))
    (tmp_path / "notes.md").write_text("not checked")
    assert find_damaged([tmp_path]) == []
    for path in sorted(tmp_path.iterdir()):
        data = path.read_bytes()
        path.write_bytes(data[: len(data) - 9])
    assert {p.name: why for p, why in find_damaged([tmp_path])} == {
        "c.ply": "cut short (5,991 of 6,000 bytes of points)",
        "t.parquet": "not a whole Parquet file (its footer is missing)",
        "d.npy": "cut short (4,791 of 4,800 bytes)",
        "v.npz": "not a whole zip archive (its directory is missing)",
        "l.png": "cut short (no PNG end chunk)",
        "i.jpg": "cut short (a picture misses its end-of-image marker)",
    }
    (tmp_path / "e.parquet").write_bytes(b"")
    assert damage(tmp_path / "e.parquet") == "empty"
    visual = plain_jpeg(64, 48)  # DJI's padded R-JPEG is whole, not cut short
    (tmp_path / "r.jpg").write_bytes(r_jpeg(visual, np.zeros((48, 64), np.uint16), visual))
    assert damage(tmp_path / "r.jpg") is None


def test_a_damaged_file_moves_aside_with_its_folder_output_and_nothing_is_deleted(tmp_path):
    from segfly.project.integrity import rebuild_damaged

    labels = tmp_path / "results" / "s" / "labels" / "40m"
    write_image(labels / "a.png", np.zeros((8, 8), np.uint8))
    write_image(labels / "b.png", np.zeros((8, 8), np.uint8))
    (labels / ".snakemake_timestamp").touch()
    (labels / "b.png").write_bytes((labels / "b.png").read_bytes()[:-4])
    table = tmp_path / "results" / "s" / "frames.parquet"
    table.write_bytes(b"PAR1 cut")
    lines = rebuild_damaged([tmp_path / "results"], tmp_path)
    assert len(lines) == 2 and not labels.exists() and not table.exists()
    moved = list((tmp_path / ".snakemake" / "damaged").glob("*/results/s"))
    assert len(moved) == 1 and sorted(p.name for p in (moved[0] / "labels" / "40m").iterdir()) == [
        ".snakemake_timestamp",
        "a.png",
        "b.png",
    ]
    assert any(line.startswith(f"{labels / 'b.png'}: damaged (cut short (no PNG end chunk)); moved") for line in lines)


@pytest.mark.slow
def test_a_rerun_rebuilds_a_manifest_cut_short(tiny_oracle_build, tmp_path):
    import shutil

    from conftest import copy_build
    from support.projects import ORACLE_TARGET, snakemake

    root = copy_build(tiny_oracle_build, tmp_path / "p")
    frames = next((root / "results").glob("*/frames.parquet"))
    expected = pd.read_parquet(frames)
    frames.write_bytes(frames.read_bytes()[:100])
    shutil.rmtree(root / ORACLE_TARGET)  # what the user asks for again reads the manifest
    run = snakemake(root, "-j2", ORACLE_TARGET)
    assert run.returncode == 0, run.stderr[-3000:]
    assert f"{frames.relative_to(root)}: damaged (not a whole Parquet file" in run.stderr
    pd.testing.assert_frame_equal(pd.read_parquet(frames), expected)


def test_a_ply_cut_short_names_itself_when_read(tmp_path):
    from segfly.geometry.cloud import CloudError, read_ply, write_ply

    write_ply(tmp_path / "c.ply", np.zeros((100, 3)))
    (tmp_path / "c.ply").write_bytes((tmp_path / "c.ply").read_bytes()[:-30])
    with pytest.raises(CloudError, match=r"c.ply: cut short \(97 of the 100 points"):
        read_ply(tmp_path / "c.ply")


# ---- 10. a disk that fills during a NumPy write says so


def test_a_numpy_write_cut_short_is_a_disk_full_error_naming_the_file(tmp_path, monkeypatch):
    def short_write(file, array, **kwargs):
        raise OSError("76800 requested and 8160 written")  # numpy's words when the disk fills; no errno

    monkeypatch.setattr(np, "save", short_write)
    with pytest.raises(DiskFullError, match=r"d.npy: disk full \(No space left on device\): nothing was written"):
        write_npy(tmp_path / "d.npy", np.zeros(9600))
    assert list(tmp_path.iterdir()) == []


# ---- 12. a survey folder that says nonsense


def test_a_pair_of_two_rgb_frames_and_two_frames_of_one_image_are_refused(survey_copy):
    poses = pd.read_csv(survey_copy / "poses.csv", dtype=str)
    rgb = poses.index[poses.modality == "rgb"]
    edit_poses(survey_copy, pair_id=(rgb[0], poses.frame_id[rgb[1]]), image=(rgb[2], poses.image[rgb[3]]))
    with pytest.raises(SurveyError) as err:
        validate_survey(survey_copy, _taxonomy())
    message = str(err.value)
    assert (
        f"pair_id '{poses.frame_id[rgb[1]]}' is another rgb frame (a pair is one RGB and one thermal frame)" in message
    )
    assert f"frames {poses.frame_id[rgb[2]]}, {poses.frame_id[rgb[3]]} share one image {poses.image[rgb[3]]}" in message


def test_a_principal_point_outside_the_image_and_a_negative_accuracy_are_refused(survey_copy):
    import yaml

    cameras = yaml.safe_load((survey_copy / "cameras.yaml").read_text())
    cameras["rgb"]["cx"] = -1.0e9
    (survey_copy / "cameras.yaml").write_text(yaml.safe_dump(cameras))
    with pytest.raises(SurveyError, match=r"camera rgb: cx -1000000000.0 is outside the image \(0 to width - 1"):
        validate_survey(survey_copy, _taxonomy())
    survey = yaml.safe_load((survey_copy / "survey.yaml").read_text())
    survey["pose_accuracy"]["position_m"] = -0.5
    (survey_copy / "survey.yaml").write_text(yaml.safe_dump(survey))
    with pytest.raises(SurveyError, match="pose_accuracy must be"):
        validate_survey(survey_copy, _taxonomy())


# ---- 13. small ones


def test_a_jpeg_label_is_named_not_ignored(tmp_path, taxonomy):
    from segfly.labels.labelling import accept_labels

    labels = tmp_path / "labels"
    write_image(labels / "f1.jpg", np.zeros((8, 8, 3), np.uint8))
    frames = pd.DataFrame({"frame_id": ["f1"], "modality": ["rgb"], "altitude_m": [40], "width": [8], "height": [8]})
    with pytest.raises(ValueError, match=r"f1.jpg: labels must be PNG files"):
        accept_labels("s", frames, frames[["frame_id"]], labels, taxonomy, tmp_path / "out", "list.csv", "pack")
    assert not (tmp_path / "out").exists()


def test_a_forced_ingest_says_replacing_only_when_it_replaces(tmp_path, caplog):
    folder = tmp_path / "dji"
    out = folder / "survey"
    folder.mkdir()
    (folder / "DJI_0001.JPG").write_bytes(shot_jpeg(_jpeg(), _shot()))
    out.mkdir()
    (out / "kept.JPG").write_bytes(shot_jpeg(_jpeg(), _shot(latitude=50.80001)))
    (folder / "DJI_0002.JPG").symlink_to(out / "kept.JPG")  # the DJI folder links to a photo kept in the output
    caplog.set_level("WARNING")
    with pytest.raises(ValueError, match="holds the photos that"):
        ingest_folder(folder, out, "s", force=True)
    assert "replacing it" not in caplog.text and (out / "kept.JPG").exists()


def test_a_checkpoint_that_is_not_weights_gets_no_advice_to_unpickle_it(tmp_path):
    torch = pytest.importorskip("torch")
    from segfly.firefly.vit import VitConfig, load_encoder

    path = tmp_path / "encoder.pth"
    torch.save({"model": Path("x")}, path)
    with pytest.raises(ValueError) as err:
        load_encoder(VitConfig(embed_dim=16, depth=1, num_heads=2), path)
    assert str(err.value).startswith(f"{path}: refused: the checkpoint holds pickled objects") and (
        "weights_only" not in str(err.value)
    )


def test_generate_survey_refuses_what_is_not_its_own_unless_forced(tmp_path, taxonomy):
    out = tmp_path / "s"
    out.mkdir()
    (out / "survey.yaml").write_text("format: segfly-survey/1\nsource: {tool: my own}\n")
    with pytest.raises(ValueError, match="already holds what segfly synth did not write"):
        generate_survey(out, "s", tiny_config(size_m=10.0, thermal=False), taxonomy)
    assert (out / "survey.yaml").read_text().endswith("my own}\n")
