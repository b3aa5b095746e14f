"""Project folders for the workflow tests: .test/'s configuration with a sheet and config sections of a test's
choosing, and Snakemake run on them."""

import shutil
import subprocess
import sys
from pathlib import Path

import yaml
from conftest import REPO, TEST_CONFIG

SNAKEMAKE = [sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile")]
SHEET = (TEST_CONFIG / "scenes.tsv").read_text()
ONE_SCENE = SHEET.splitlines()[0] + "\n" + SHEET.splitlines()[1] + "\n"
ORACLE = {"source": "oracle", "oracle": {"min_views": 1}}
ORACLE_TARGET = "results/dataset/statistics"  # what the oracle one-scene projects build (conftest.tiny_oracle_build)


def make_project(root: Path, sheet: str = SHEET, **changes) -> Path:
    """A project folder holding .test/'s configuration with ``sheet`` as its scene sheet and the top-level
    config sections in ``changes`` replaced."""
    shutil.copytree(TEST_CONFIG, root / "config")  # the taxonomy link copied as its file
    (root / "config" / "scenes.tsv").write_text(sheet)
    config = yaml.safe_load((TEST_CONFIG / "config.yaml").read_text())
    (root / "config" / "config.yaml").write_text(yaml.safe_dump({**config, **changes}))
    return root


def snakemake(root: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(SNAKEMAKE + ["--directory", str(root), *args], capture_output=True, text=True)
