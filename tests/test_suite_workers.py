"""`make test` runs on pytest-xdist workers: the tests of one build fixture must share a worker, or the build is made
once per worker (pytest-xdist 3.8 under pytest 9 split them silently: the suite ran the tiny build twice)."""

import subprocess
import sys
from pathlib import Path

CONFTEST = Path(__file__).with_name("conftest.py")

# A project whose session fixture stands in for tiny_build (it records the worker that made it), grouped by the
# suite's own collection hook.
PROJECT_CONFTEST = f"""
import importlib.util, os, pytest
spec = importlib.util.spec_from_file_location("suite_conftest", {str(CONFTEST)!r})
suite = importlib.util.module_from_spec(spec)
spec.loader.exec_module(suite)
pytest_collection_modifyitems = suite.pytest_collection_modifyitems

@pytest.fixture(scope="session")
def tiny_build():
    with open("builds.txt", "a") as f:
        f.write(os.environ["PYTEST_XDIST_WORKER"] + "\\n")
"""
TESTS = """
import time, pytest

@pytest.mark.parametrize("i", range(6))
def test_uses_the_build(tiny_build, i):
    time.sleep(0.1)

@pytest.mark.parametrize("i", range(6))
def test_needs_no_build(i):
    time.sleep(0.1)
"""


def test_the_tests_of_a_build_share_one_worker(tmp_path):
    (tmp_path / "conftest.py").write_text(PROJECT_CONFTEST)
    (tmp_path / "test_grouped.py").write_text(TESTS)
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-n", "2", "--dist", "loadgroup", "-q", "-p", "no:cacheprovider", "."],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "12 passed" in run.stdout
    assert len((tmp_path / "builds.txt").read_text().split()) == 1  # made once, on one worker
