"""The Snakemake workflow: lint, a whole run of a tiny configuration (built once, conftest.tiny_build, one promise
per test), incremental reruns, bad sheets."""

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import REPO, copy_build
from segfly_release import check_imagefolder, check_loads, check_tree, datasets, expected_splits
from support.projects import ONE_SCENE, ORACLE, ORACLE_TARGET, SHEET, SNAKEMAKE, make_project, snakemake

from segfly.base.io import read_image, write_label
from segfly.dataset.publish import publish


def test_lint_is_clean():
    result = subprocess.run(SNAKEMAKE + ["--lint"], capture_output=True, text=True, cwd=REPO)
    assert result.returncode == 0, result.stdout + result.stderr


# ---- the whole tiny build (conftest.tiny_build, built once): one promise per test


@pytest.mark.slow
def test_the_manifest_holds_every_scene_modality_and_split(tiny_build):
    frames = pd.read_parquet(tiny_build / "results" / "frames.parquet")
    assert set(frames.scene) == {"tiny_rgb", "tiny_rgbt"}
    assert set(frames[frames.scene == "tiny_rgbt"].modality) == {"rgb", "thermal"}
    assert set(frames[frames.scene == "tiny_rgb"].split) == {"train"}
    assert "| tiny_rgbt | test | thermal | 40 |" in (tiny_build / "results" / "frames_summary.md").read_text()


@pytest.mark.slow
def test_every_scene_has_previews_and_a_synthetic_check(tiny_build):
    for scene in ("tiny_rgb", "tiny_rgbt"):
        assert (tiny_build / "results" / scene / "previews" / "flight_plan.png").stat().st_size > 0
        assert (tiny_build / "results" / scene / "previews" / "samples.jpg").stat().st_size > 0
        check = pd.read_parquet(tiny_build / "results" / scene / "synth_check" / "consistency.parquet")
        assert (check.label_agreement > 0.9).all()
        assert (tiny_build / "logs" / "synth" / f"{scene}.log").read_text().count("render") >= 2
    assert (tiny_build / "benchmarks" / "synth" / "tiny_rgb.tsv").exists()


@pytest.mark.slow
def test_labels_transfer_and_the_reconstruction_beats_the_recorded_poses(tiny_build):
    transfer = pd.read_parquet(tiny_build / "results" / "evaluation" / "transfer.parquet")
    rgb = transfer[(transfer.modality == "rgb") & (transfer.altitude == "combined")]
    assert len(rgb) == 2 and (rgb.accuracy > 0.8).all()
    recon = pd.read_parquet(tiny_build / "results" / "evaluation" / "reconstruction.parquet")
    assert set(recon.scene) == {"tiny_rgb", "tiny_rgbt"} and set(recon.modality) == {"rgb"}
    overall = recon[recon.altitude_m == "all"]
    assert (overall.registered == overall.frames).all() and (overall.median_distance_m < 0.15).all()
    assert (overall.refined_median_m < overall.recorded_median_m).all()
    comparison = pd.read_parquet(tiny_build / "results" / "evaluation" / "geometry_comparison.parquet")
    assert set(comparison.geometry) == {"reconstruction", "oracle"}
    lifted = pd.read_parquet(tiny_build / "results" / "tiny_rgb" / "semantic" / "lift_stats.parquet").iloc[0]
    assert (lifted.votes_through, lifted.class_prior) == ("zbuffer", "occufly")  # the defaults
    assert (
        "votes through the z-buffer test: lift.visibility: zbuffer"
        in (tiny_build / "logs/lift/tiny_rgb.log").read_text()
    )


@pytest.mark.slow
def test_the_evaluation_tables_and_the_ablation_at_both_scales(tiny_build):
    evaluation = tiny_build / "results" / "tiny_rgb" / "evaluation"
    for table in ("ablation", "tradeoff", "class_frequency", "lifting", "geometry_comparison"):
        assert (evaluation / f"{table}.md").exists()
    ablation = pd.read_parquet(evaluation / "ablation.parquet")
    assert len(ablation) == 8 and set(ablation.scale) == {1, 2}  # four variants at each scale
    assert (ablation[ablation.scale == 2].width == 2 * ablation[ablation.scale == 1].width.iloc[0]).all()
    assert (tiny_build / "results" / "tiny_rgbt" / "evaluation" / "thermal_true_poses.md").exists()
    listing = pd.read_csv(tiny_build / "results" / "tiny_rgb" / "sources" / "annotation_list.csv")
    panel = read_image(evaluation / "manual_vs_pseudo.jpg")
    assert panel.shape[0] >= min(3, len(listing)) * 240 and panel.shape[1] > 4 * 300  # 4 tiles per source frame
    assert "<h2>ablation</h2>" in (evaluation / "tables.html").read_text()


@pytest.mark.slow
def test_the_sources_cover_the_cloud_and_each_has_its_manual_label(tiny_build):
    coverage = pd.read_parquet(tiny_build / "results" / "tiny_rgb" / "sources" / "coverage.parquet")
    assert coverage.cells_over[0] == "cloud" and coverage.coverage[0] > 0.99  # in view of a source
    assert 0 < coverage.coverage_zbuffer[0] <= coverage.coverage[0]
    listing = pd.read_csv(tiny_build / "results" / "tiny_rgb" / "sources" / "annotation_list.csv")
    assert len(list((tiny_build / "resources" / "annotations" / "tiny_rgb").glob("*.png"))) == len(listing)


@pytest.mark.slow
def test_the_dataset_is_segflys_tree_and_loads_as_segfly_does(tiny_build, tmp_path):
    frames = pd.read_parquet(tiny_build / "results" / "frames.parquet")
    dataset = tiny_build / "results" / "dataset"
    exported = check_tree(dataset, image_suffixes=set(frames.image_path.map(lambda p: Path(p).suffix)))
    assert exported == {"RGB": (frames.modality == "rgb").sum(), "thermal": (frames.modality == "thermal").sum()}
    check_loads(dataset, frames, tmp_path / "hf_cache")  # load_dataset(dataset, "RGB"|"thermal"), offline, by split
    check_imagefolder(dataset, exported, tmp_path / "hf_imagefolder")  # as SegFly's download loads
    publish(dataset, tmp_path / "hub")  # the Hub copy: the same splits from the Parquet shards
    for config, counts in expected_splits(frames).items():
        shards = datasets.load_dataset(str(tmp_path / "hub"), config, cache_dir=str(tmp_path / "hub_cache" / config))
        assert {split: len(rows) for split, rows in shards.items()} == counts
    assert (dataset / "pointclouds" / "tiny_rgb.ply").exists()
    assert (dataset / "statistics" / "sample_counts.md").exists()


@pytest.mark.slow
def test_the_report_holds_the_figures(tiny_build, tmp_path):
    report = snakemake(tiny_build, "--report", str(tmp_path / "report.html"))
    assert report.returncode == 0, report.stderr[-2000:]
    html = (tmp_path / "report.html").read_text()
    for item in ("manual_vs_pseudo.jpg", "class_frequencies.png", "summary.html", "flight_plan.png", "tables.html"):
        assert item in html, item


# Written by evaluation_summary only when a scene has them (which the scenes' own evaluations decide), so not
# declared: a run without one removes an earlier run's (io.write_optional_table).
SUMMARY_TABLES = (
    "class_iou",
    "edge_distance",
    "source_class_recall",
    "geometry_comparison",
    "tradeoff",
    "resolution",
    "reconstruction",
    "registration_warps",
    "registration_poses",
    "registration_within_px",
)


def test_every_file_the_build_writes_is_a_declared_output(tiny_build):
    """Snakemake removes a failed job's declared outputs, so a table's Parquet twin left undeclared outlived a failed
    rerun beside its removed Markdown. Besides the caches under work/ (kept for a resumed run) and the summary's
    optional tables, every file under results/ is an output of a job of `all`, or inside a directory one."""
    summary = snakemake(tiny_build, "--summary", "all")
    assert summary.returncode == 0, summary.stderr[-2000:]
    declared = {line.split("\t")[0] for line in summary.stdout.splitlines()[1:] if "\t" in line}
    folders = tuple(f"{d}/" for d in declared if (tiny_build / d).is_dir())
    optional = {f"results/evaluation/{name}{suffix}" for name in SUMMARY_TABLES for suffix in (".md", ".parquet")}
    written = [p.relative_to(tiny_build).as_posix() for p in (tiny_build / "results").rglob("*") if p.is_file()]
    assert len(written) > 100
    undeclared = [
        p
        for p in written
        if p not in declared and not p.startswith(folders) and "/work/" not in p and p not in optional
    ]
    assert undeclared == []


@pytest.mark.slow
def test_a_label_edit_reruns_that_scene_only_and_a_forced_ingest_its_products(tiny_build, tmp_path):
    """Editing one scene's manual labels reruns that scene's lifting, rendering and evaluation only (Snakemake
    compares checksums: a touch alone is not an edit); then nothing is left to do, and forcing one scene's
    ingest redoes that scene's products only. On a copy of the build."""
    root = copy_build(tiny_build, tmp_path / "project")
    listing = pd.read_csv(root / "results" / "tiny_rgb" / "sources" / "annotation_list.csv")
    label = root / "resources" / "annotations" / "tiny_rgb" / f"{listing.frame_id[0]}.png"
    edited = read_image(label, grayscale=True)
    edited[:20, :20] = 4  # a person paints gravel into one corner
    write_label(label, edited)
    plan = snakemake(root, "-n", "all").stdout
    assert re.search(r"lift_labels\s+1\n", plan) and re.search(r"render_labels\s+1\n", plan), plan
    assert re.search(r"evaluate_scene\s+1\n", plan) and "tiny_rgbt" not in plan.split("Job stats")[0]
    assert not re.search(r"\n(sfm|mvs)\s+\d", plan)  # labels are no input of the reconstruction
    assert re.search(r"export_frames\s+1\n", plan) and re.search(r"dataset_statistics\s+1\n", plan), plan
    assert snakemake(root, "-j2", "all").returncode == 0

    assert "Nothing to be done" in snakemake(root, "-n", "all").stdout
    plan = snakemake(root, "-n", "results/tiny_rgb/previews", "--forcerun", "ingest")  # previews only
    assert plan.returncode == 0, plan.stderr
    assert "tiny_rgbt" not in plan.stdout and "synth_survey" not in plan.stdout
    assert re.search(r"ingest\s+1\n", plan.stdout) and re.search(r"previews\s+1\n", plan.stdout)


@pytest.mark.slow  # three plans of the whole tiny workflow
def test_thermal_labels_wait_for_registration_and_rgb_labels_do_not(tmp_path):
    """A scene whose registration fails still builds its RGB labels (snakemake -k)."""
    root = make_project(tmp_path / "project", reconstruction={"modalities": ["rgb", "thermal"]})
    rgb = snakemake(root, "-n", "results/tiny_rgbt/labels/rgb/40m").stdout
    thermal = snakemake(root, "-n", "results/tiny_rgbt/labels/thermal/40m").stdout
    assert "register_thermal" not in rgb and re.search(r"render_labels\s+1\n", rgb), rgb
    assert re.search(r"register_thermal\s+1\n", thermal) and re.search(r"sfm\s+2\n", thermal), thermal
    everything = snakemake(root, "-n", "all").stdout
    assert re.search(r"rgb_aligned\s+1\n", everything) and re.search(r"evaluate_registration\s+1\n", everything)
    assert re.search(r"registration_features\s+1\n", everything), everything  # measured without truth too
    assert re.search(r"registration_summary\s+1\n", everything), everything


@pytest.mark.slow
def test_a_scene_that_cannot_register_fails_alone_and_keeps_its_rgb_part(tmp_path):
    """Thermal frames reconstructed, registration refused (a bar no thermal cloud meets stands in for
    a wrong calibration): the scene's error is named, and with -k its RGB labels are still built (the scene's labels
    as targets, not `all`: the evaluation and export add minutes of CPU and nothing to what is shown)."""
    thermal = {
        "width": 320,
        "height": 256,
        "fx": 360.0,
        "fy": 360.0,
        "cx": 160.6,
        "cy": 127.6,
        "k1": -0.24,
        "k2": 0.14,
        "p1": 0.001,
        "p2": 0.0012,
        "k3": -0.04,
    }
    root = make_project(
        tmp_path / "project",
        SHEET.splitlines()[0] + "\n" + SHEET.splitlines()[2] + "\n",
        reconstruction={"modalities": ["rgb", "thermal"], "mvs": {"min_views": 2}},
        registration={"icp": {"min_fitness": 0.999}},
        selfcheck={"enabled": False},
    )  # checked on tiny_build; here ~a minute of CPU for nothing
    config = yaml.safe_load((root / "config" / "config.yaml").read_text())
    config["synthetic"]["scenes"]["tiny_rgbt"]["thermal_camera"] = thermal
    (root / "config" / "config.yaml").write_text(yaml.safe_dump(config))
    run = snakemake(root, "-k", "-j2", "results/tiny_rgbt/labels/rgb/40m", "results/tiny_rgbt/labels/thermal/40m")
    assert run.returncode != 0
    assert "scene tiny_rgbt: the thermal cloud does not align to the RGB cloud: fitness" in run.stderr
    frames = pd.read_parquet(root / "results" / "tiny_rgbt" / "frames.parquet")
    rgb = set(frames.frame_id[frames.modality == "rgb"])
    assert {p.stem for p in (root / "results" / "tiny_rgbt" / "labels" / "rgb" / "40m").glob("*.png")} == rgb
    assert (root / "results" / "tiny_rgbt" / "semantic" / "semantic.ply").exists()
    assert not (root / "results" / "tiny_rgbt" / "labels" / "thermal").exists()
    assert not (root / "results" / "tiny_rgbt" / "registration").exists()


def _run_until(root: Path, target: str, ready, timeout_s: float = 300.0) -> None:
    """Start `snakemake -j2 <target>` and kill it hard (SIGKILL to its process group) once ``ready()`` holds."""
    import os
    import signal
    import time

    run = subprocess.Popen(
        SNAKEMAKE + ["--directory", str(root), "-j2", target],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + timeout_s
    while not ready() and run.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    assert run.poll() is None, "the run ended before the point it was to be killed at"
    os.killpg(run.pid, signal.SIGKILL)
    run.wait()


def _outputs(root: Path) -> dict:
    """Every label, dataset file and survey image of a finished tiny run, by relative path."""
    files = [
        *(root / "results" / "tiny_rgb" / "labels").rglob("*.png"),
        *(root / "results" / "dataset").rglob("*.png"),
        *(root / "resources" / "surveys" / "tiny_rgb" / "images").rglob("*.jpg"),
    ]
    return {str(p.relative_to(root)): p.read_bytes() for p in files}


@pytest.mark.slow
def test_a_killed_run_resumes_to_the_same_outputs(tiny_oracle_build, tmp_path):
    """Killed mid-synthesis and again mid-rendering, a rerun completes with what an uninterrupted run makes."""
    reference, killed = tiny_oracle_build, make_project(tmp_path / "killed", ONE_SCENE, geometry=ORACLE)
    partial = killed / "resources" / "surveys" / ".tiny_rgb.partial" / "images"
    _run_until(killed, ORACLE_TARGET, lambda: len(list(partial.rglob("*.jpg"))) >= 5)
    assert not (killed / "resources" / "surveys" / "tiny_rgb").exists()
    assert snakemake(killed, "--unlock").returncode == 0
    _run_until(killed, ORACLE_TARGET, lambda: (killed / "results" / "tiny_rgb" / "semantic" / "semantic.ply").exists())
    assert snakemake(killed, "--unlock").returncode == 0
    rerun = snakemake(killed, "-j2", ORACLE_TARGET, "--rerun-incomplete")
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    expected, got = _outputs(reference), _outputs(killed)
    assert len(expected) > 20 and got.keys() == expected.keys()
    assert [k for k in expected if got[k] != expected[k]] == []


def test_bad_scene_sheet_stops_with_a_message(tmp_path):
    root = make_project(tmp_path / "bad", SHEET.replace("\ttrain\t", "\ttraining\t"))
    run = snakemake(root, "-n", "all")
    assert run.returncode != 0
    assert "training" in run.stdout + run.stderr


def test_real_scene_needs_a_survey_folder(tmp_path):
    root = make_project(tmp_path / "bad", SHEET + "field\t\t\t0\tval\t\t\n")
    run = snakemake(root, "-n", "all")
    assert run.returncode != 0
    assert "scene field: give a survey folder" in run.stdout + run.stderr


def test_a_dji_scene_is_ingested_then_reconstructed(tmp_path):
    sheet = "scene\tdji\tsplit\nfield\tdji_images\ttest\n"
    root = make_project(tmp_path / "project", sheet)
    (root / "dji_images").mkdir()
    plan = snakemake(root, "-n", "all")
    assert plan.returncode == 0, plan.stderr
    # what it reconstructs its manifest says (a checkpoint): its gates are planned, the SfM once it is ingested
    assert re.search(r"ingest_dji\s+1\n", plan.stdout) and re.search(r"reconstruction_gates\s+1\n", plan.stdout)
    both = make_project(tmp_path / "both", "scene\tdji\tsurvey\tsplit\nfield\tdji_images\tsurvey\ttest\n")
    run = snakemake(both, "-n", "all")
    assert run.returncode != 0 and "give one of survey, dji, synthetic" in run.stdout + run.stderr


def test_a_synthetic_scene_written_as_a_dji_folder_plans_ingest_dji_and_the_real_scene_chain(tmp_path):
    sheet = "scene\tsynthetic\tformat\tseed\tsplit\nmavic\trgbt\tdji\t4\ttest\n"
    root = make_project(tmp_path / "project", sheet)
    plan = snakemake(root, "-n", "all")
    assert plan.returncode == 0, plan.stderr
    for rule in (  # the SfM and the lifting once the manifest (a checkpoint) says what the scene was flown with
        "synth_dji",
        "ingest_dji",
        "ingest",
        "reconstruction_gates",
        "select_sources",
        "accept_labels",
        "evaluate_held_out",
        "scene_summary",
    ):
        assert re.search(rf"\n{rule}\s+1\n", plan.stdout), (rule, plan.stdout)
    assert "synth_survey" not in plan.stdout and "evaluate_scene" not in plan.stdout  # no truth/ in its survey
    jobs = {j.split(":")[0]: j for j in plan.stdout.split("\nrule ")[1:]}
    assert "output: resources/dji/mavic, resources/dji/mavic_truth" in jobs["synth_dji"]
    assert "input: resources/dji/mavic\n" in jobs["ingest_dji"] + "\n"
    assert "resources/dji/mavic_truth" in jobs["accept_labels"].split("output:")[0]  # truth stands in for labels


def test_the_default_profile_plans_the_build(tmp_path):
    root = make_project(tmp_path / "project")
    plan = snakemake(root, "--profile", str(REPO / "profiles" / "default"), "-n", "all")
    assert plan.returncode == 0, plan.stderr
    assert re.search(r"synth_survey\s+2\n", plan.stdout), plan.stdout


def test_the_slurm_profile_gives_jobs_their_threads_whatever_cores_the_planning_machine_has(tmp_path):
    """On this 2-core machine the SLURM profile's SfM job still asks for its 16 threads (sbatch --cpus-per-task): as
    the workflow profile it replaces the default one's `cores: all`, which would cut them to this machine's cores."""
    root = make_project(tmp_path / "project", reconstruction={"modalities": ["rgb"]})
    plan = snakemake(
        root,
        "--workflow-profile",
        str(REPO / "profiles" / "slurm"),
        "-n",
        "results/tiny_rgb/reconstruction/rgb/sparse/model",
    )
    assert plan.returncode == 0, plan.stderr[-2000:]
    sfm = plan.stdout.split("\nrule sfm:")[1].split("\n\n")[0]
    assert re.search(r"threads: 16\n", sfm), sfm
    for page in ("README.md", "docs/running.md", "docs/firefly.md"):  # the command the pages give
        assert "--profile profiles/slurm" not in (REPO / page).read_text(), page


def _pins(name: str) -> set[str]:
    """Pins of envs/<name>, following ``-r`` includes."""
    pins = set()
    for line in (REPO / "envs" / name).read_text().splitlines():
        line = line.strip()
        if line.startswith("-r "):
            pins |= _pins(line[3:])
        elif line and not line.startswith("#"):
            pins.add(line)
    return pins


@pytest.mark.parametrize("conda, pip", [("segfly.yaml", "requirements.txt"), ("firefly.yaml", "firefly.txt")])
def test_conda_environment_pins_match_requirements(conda, pip):
    """envs/*.yaml (for --sdm conda) list exactly the pins of the pip files, less the driver's tools, then
    segfly itself (the checkout common.smk names in $SEGFLY_SOURCE)."""
    pins = _pins(pip)
    env = yaml.safe_load((REPO / "envs" / conda).read_text())
    listed = next(d["pip"] for d in env["dependencies"] if isinstance(d, dict))
    tools = {p for p in pins if p.split("==")[0] in ("snakemake", "snakemake-executor-plugin-slurm", "pytest")}
    assert set(listed[:-1]) == pins - tools and listed[-1] == "-e ${SEGFLY_SOURCE}"


@pytest.mark.slow  # four plans of the whole tiny workflow
def test_firefly_is_off_in_all_and_its_smoke_target_plans_every_stage_on_the_cpu(tmp_path):
    root = make_project(tmp_path / "project")
    assert "rule train_firefly_rgb" not in snakemake(root, "-n", "all").stdout
    smoke = snakemake(root, "-n", "firefly_smoke").stdout
    for rule, jobs in (
        ("train_firefly_rgb", 2),
        ("adapt_firefly_rgbt", 1),
        ("finetune_firefly_thermal", 3),
        ("evaluate_firefly", 1),
    ):
        assert re.search(rf"{rule}\s+{jobs}\n", smoke), smoke
    assert "rule train_firefly_rgb" in smoke and "gpu=0" in smoke and "gpu=1" not in smoke
    cpu = snakemake(root, "-n", "firefly_cpu").stdout  # the stand-in encoder, then every regime per seed (0, 1)
    for rule, jobs in (
        ("pretrain_firefly_encoder", 1),
        ("train_firefly_rgb", 4),
        ("adapt_firefly_rgbt", 2),
        ("finetune_firefly_thermal", 6),
        ("evaluate_firefly", 2),
        ("firefly_cpu_tables", 1),
    ):
        assert re.search(rf"{rule}\s+{jobs}\n", cpu), cpu
    assert "wildcards: run=cpu-seed1" in cpu and "gpu=1" not in cpu
    enabled = make_project(tmp_path / "enabled", firefly={"enabled": True, "fusion": True})
    full = snakemake(enabled, "-n", "all").stdout
    assert re.search(r"finetune_firefly_thermal\s+4\n", full) and "gpu=1" in full, full  # 3 regimes + fusion


def test_the_rendering_ablation_beyond_all_is_its_own_target(tmp_path):
    """`all` scores the ablation at evaluation.ablation_scales inside evaluate_scene; the target
    rendering_ablation runs it at ablation_target_scales, one job per synthetic scene, into ablation/."""
    root = make_project(tmp_path / "project", evaluation={"ablation_scales": [1], "ablation_target_scales": [1, 3]})
    plan = snakemake(root, "-n", "all")
    assert plan.returncode == 0, plan.stderr
    # No rendering_ablation job in the plan (the test's own folder name holds the word, so match job lines).
    assert re.search(r"\nevaluate_scene\s+2\n", plan.stdout) and not re.search(r"\nrendering_ablation", plan.stdout)
    plan = snakemake(root, "-n", "rendering_ablation").stdout
    assert re.search(r"\nrendering_ablation_scene\s+2\n", plan), plan
    assert "output: results/tiny_rgb/ablation\n" in plan and "log: logs/ablation/tiny_rgb.log" in plan


def _real_survey(tiny_survey, out: Path, altitudes=(35, 60)) -> pd.DataFrame:
    """The tiny survey as a real one (no truth/), its flight lines split into two altitude levels (tags only:
    the images move into their level's folder); returns its true labels' folder."""
    shutil.copytree(tiny_survey, out, ignore=shutil.ignore_patterns("truth"))
    poses = pd.read_csv(out / "poses.csv")
    poses["altitude_m"] = np.where(np.arange(len(poses)) < len(poses) // 2, *altitudes)
    for k, row in poses.iterrows():
        image = Path(row.image)
        moved = Path("images", row.modality, f"{row.altitude_m}m", image.name)
        (out / moved).parent.mkdir(parents=True, exist_ok=True)
        shutil.move(out / image, out / moved)
        poses.loc[k, "image"] = str(moved)
    poses.to_csv(out / "poses.csv", index=False)
    survey = yaml.safe_load((out / "survey.yaml").read_text())
    (out / "survey.yaml").write_text(yaml.safe_dump({**survey, "altitudes_m": list(altitudes)}))
    return poses


def test_a_mixed_sheet_plans_every_scene_the_whole_way(tmp_path, tiny_survey):
    sheet = (
        SHEET.splitlines()[0]
        + "\tdji\n"
        + SHEET.splitlines()[1]
        + "\t\n"
        + "field\tfield_survey\t\t0\ttest\tsummer\trural\t\ndrone\t\t\t0\tval\t\t\tdji_images\n"
    )
    root = make_project(
        tmp_path / "project",
        sheet,
        reconstruction={"modalities": ["rgb"], "reference": {"field": {"cloud": "reference.ply"}}},
    )
    shutil.copytree(tiny_survey, root / "field_survey", ignore=shutil.ignore_patterns("truth"))
    (root / "field_survey" / "labels").mkdir()
    label = next((tiny_survey / "truth" / "labels").iterdir())
    shutil.copy(label, root / "field_survey" / "labels" / label.name)
    (root / "dji_images").mkdir()
    (root / "reference.ply").write_text("")
    ingested = snakemake(root, "-j1", "results/field/frames.parquet")  # its manifest: what it builds
    assert ingested.returncode == 0, ingested.stdout[-3000:]
    plan = snakemake(root, "-n", "all")
    assert plan.returncode == 0, plan.stderr
    jobs = plan.stdout.split("\nrule ")
    previews = next(j for j in jobs if j.startswith("previews:") and "output: results/field/previews" in j)
    assert f"field_survey/labels/{label.name}" in previews.split("output:")[0]  # an edit rebuilds the previews
    summary = next(j for j in jobs if j.startswith("evaluation_summary:"))
    inputs = summary.split("input: ")[1].split("\n")[0].split(", ")
    assert "results/field/reconstruction/rgb/reference.parquet" in inputs  # the real scene's table, not its cloud
    assert all(p.endswith((".parquet", "evaluation")) for p in inputs), inputs
    for scene in ("field", "drone"):  # the real scenes: labelling loop, lifting and their summary
        assert f"output: results/{scene}/sources/to_label" in plan.stdout
        assert f"output: results/{scene}/summary.md" in plan.stdout
    # lifting: tiny_rgb and field; the DJI scene's once its manifest (a checkpoint) says what it was flown with
    assert re.search(r"lift_labels\s+2\n", plan.stdout) and re.search(r"accept_labels\s+2\n", plan.stdout)
    assert re.search(r"evaluate_scene\s+1\n", plan.stdout) and re.search(r"evaluate_held_out\s+2\n", plan.stdout)


@pytest.mark.slow
def test_a_real_scene_stops_for_labels_then_builds_and_a_label_edit_reruns_no_reconstruction(tmp_path, tiny_survey):
    root = make_project(tmp_path / "project", "scene\tsurvey\tsplit\nfield\tfield_survey\ttest\n")
    poses = _real_survey(tiny_survey, root / "field_survey")  # flown at 35 and 60 m; sources.altitude_m is 40
    first = snakemake(root, "-j2", "-k", "all")
    assert first.returncode != 0
    listing = pd.read_csv(root / "results" / "field" / "sources" / "annotation_list.csv")
    assert (
        f"scene field: {len(listing)} frames need manual labels before lifting: "
        "results/field/sources/annotation_list.csv lists them"
    ) in first.stderr
    assert "into field_survey/labels/, then rerun" in first.stderr and "Traceback" not in first.stderr
    assert (
        "sources.altitude_m is 40 m but RGB frames were flown at [35, 60] m"
        in (root / "logs" / "select_sources" / "field.log").read_text()
    )
    assert set(listing.altitude_m) == {60}
    pack = root / "results" / "field" / "sources" / "to_label"
    assert len(list((pack / "images").iterdir())) == len(listing) and (pack / "legend.csv").exists()
    assert (root / "results" / "field" / "previews").is_dir()  # what needs no label is built
    assert (root / "results" / "field" / "reconstruction" / "rgb" / "dense" / "points.ply").exists()

    labels = root / "field_survey" / "labels"
    labels.mkdir()
    others = poses[~poses.frame_id.isin(listing.frame_id)]
    thermal_held_out = list(others[others.modality == "thermal"].frame_id[::9])
    held_out = list(others[others.modality == "rgb"].frame_id[::5]) + thermal_held_out
    for frame_id in list(listing.frame_id) + held_out:
        shutil.copy(tiny_survey / "truth" / "labels" / f"{frame_id}.png", labels / f"{frame_id}.png")
    second = snakemake(root, "-j2", "all")
    assert second.returncode == 0, second.stderr[-3000:]
    dataset = root / "results" / "dataset"
    for mdir, modality in (("RGB", "rgb"), ("thermal", "thermal")):
        for alt in (35, 60):
            exported = list((dataset / mdir / "field" / f"{alt}m" / "labels").glob("*.png"))
            assert len(exported) == ((poses.modality == modality) & (poses.altitude_m == alt)).sum()
    scores = pd.read_parquet(root / "results" / "field" / "held_out" / "held_out.parquet")
    rgb = scores[(scores.modality == "rgb") & (scores.altitude == "combined")].iloc[0]
    assert rgb.frames == len(held_out) - len(thermal_held_out) and rgb.accuracy > 0.8
    summary = pd.read_parquet(root / "results" / "field" / "summary.parquet")
    assert set(zip(summary.modality, summary.altitude_m)) == {(m, a) for m in ("rgb", "thermal") for a in (35, 60)}

    # A label edit reruns this scene's labels, lifting, rendering and export, never its reconstruction.
    edited = read_image(labels / f"{listing.frame_id[0]}.png", grayscale=True)
    edited[:20, :20] = 4
    write_label(labels / f"{listing.frame_id[0]}.png", edited)
    plan = snakemake(root, "-n", "all").stdout
    for rule in (
        "accept_labels",
        "lift_labels",
        "evaluate_held_out",
        "scene_summary",
        "dataset_statistics",
        "previews",
    ):
        assert re.search(rf"\n{rule}\s+1\n", plan), (rule, plan)
    assert re.search(r"\nrender_labels\s+4\n", plan) and re.search(r"\nexport_frames\s+2\n", plan), plan
    assert not re.search(r"\n(ingest|sfm|mvs|select_sources|labelling_pack)\s+\d", plan), plan
