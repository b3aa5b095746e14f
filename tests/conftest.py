"""Shared fixtures: the project's taxonomy and one tiny synthetic RGB-T survey, generated once."""

import hashlib
import os
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from segfly.base.taxonomy import Taxonomy
from segfly.synth import SynthConfig, generate_survey

pytest.register_assert_rewrite("segfly_release")  # its checks report values, as a test module's do (before import)

REPO = Path(__file__).resolve().parents[1]

# The workflow tests' tiny configuration (.test/, runnable by hand); TINY is its generator world: a small
# world flown once at 40 m with small cameras (keeps the suite fast; same code paths).
TEST_CONFIG = REPO / ".test" / "config"
TINY = {
    k: v for k, v in yaml.safe_load((TEST_CONFIG / "config.yaml").read_text())["synthetic"].items() if k != "scenes"
}


def tiny_config(**overrides) -> SynthConfig:
    return SynthConfig.from_dict({**TINY, "seed": 5, "thermal": True, "tilt_deg": 8.0, **overrides})


def folder_state(folder: Path) -> dict:
    """Every entry under ``folder``: a link's target or a file's sha256 (a photo replaced by a link shows), for
    the tests that prove a user's folder unchanged."""
    return {
        str(p.relative_to(folder)): f"-> {os.readlink(p)}"
        if p.is_symlink()
        else hashlib.sha256(p.read_bytes()).hexdigest()
        if p.is_file()
        else "dir"
        for p in sorted(folder.rglob("*"))
    }


_BUILDS = ("tiny_build", "tiny_oracle_build")  # the session fixtures that cost minutes to make


def pytest_collection_modifyitems(items):
    """`make test` runs the suite on two workers (pytest-xdist, --dist loadgroup). A session fixture is made once
    per worker, so the tests of each build are kept on one worker: it is built once, as in a serial run."""
    for item in items:
        build = next((name for name in _BUILDS if name in item.fixturenames), None)
        if build is not None:
            item.add_marker(pytest.mark.xdist_group(build))


@pytest.fixture(scope="session", autouse=True)
def scontrol_that_gives_up(tmp_path_factory):
    """Snakemake's SLURM plugin runs `scontrol show config` at every start, SLURM used or not. Where SLURM is
    installed but its controller is down (a machine restarted after the SLURM test ran), that call waits 9 s:
    minutes over the suite's Snakemake runs. Then a wrapper that gives up after 1 s stands first on PATH; once the
    SLURM test starts the controller, it answers through the wrapper as before."""
    real = shutil.which("scontrol")
    if real is None:
        yield
        return
    try:
        subprocess.run([real, "show", "config"], capture_output=True, timeout=2)
        yield
        return
    except subprocess.TimeoutExpired:
        pass
    shim = tmp_path_factory.mktemp("bin")
    (shim / "scontrol").write_text(f'#!/bin/sh\nexec timeout 1 {real} "$@"\n')
    (shim / "scontrol").chmod(0o755)
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("PATH", f"{shim}{os.pathsep}{os.environ['PATH']}")
        yield


@pytest.fixture(scope="session")
def taxonomy() -> Taxonomy:
    return Taxonomy.load(REPO / "config" / "taxonomy.yaml")


@pytest.fixture(scope="session")
def tiny_survey(tmp_path_factory, taxonomy) -> Path:
    """A generated survey; tests must not modify it (copy it with `survey_copy`)."""
    out = tmp_path_factory.mktemp("surveys") / "tiny"
    generate_survey(out, "tiny", tiny_config(), taxonomy, workers=2)
    return out


@pytest.fixture
def survey_copy(tiny_survey, tmp_path) -> Path:
    dst = tmp_path / "survey"
    shutil.copytree(tiny_survey, dst)
    return dst


@pytest.fixture(scope="session")
def tiny_build(tmp_path_factory) -> Path:
    """.test's configuration built whole (`snakemake -j2 all`: two synthetic scenes, reconstructed), once for the
    suite: the workflow tests each read one promise from it; a test that reruns a step copies it (copy_build)."""
    from support.projects import make_project, snakemake

    root = make_project(tmp_path_factory.mktemp("tiny") / "built")
    run = snakemake(root, "-j2", "all")
    assert run.returncode == 0, run.stderr[-3000:]
    return root


@pytest.fixture(scope="session")
def tiny_oracle_build(tmp_path_factory) -> Path:
    """One synthetic RGB scene built up to its dataset (ORACLE_TARGET, oracle geometry: no reconstruction; not the
    previews, evaluation and self-check of `all`, which tiny_build has), once for the suite: the reference of the
    kill-and-resume test and the starting point of the fault tests. Copy it, never change it."""
    from support.projects import ONE_SCENE, ORACLE, ORACLE_TARGET, make_project, snakemake

    root = make_project(tmp_path_factory.mktemp("tiny_oracle") / "built", ONE_SCENE, geometry=ORACLE)
    run = snakemake(root, "-j2", ORACLE_TARGET)
    assert run.returncode == 0, run.stderr[-3000:]
    return root


def copy_build(built: Path, to: Path) -> Path:
    """A built project copied whole (file times kept: Snakemake sees the same state), for a test to change."""
    shutil.copytree(built, to, symlinks=True)
    return to
