"""The SLURM profile on a real single-node SLURM (tests/slurm/start_slurm.sh starts one as root).

Skipped where no SLURM can be started (not root, no apt), unless SEGFLY_REQUIRE_SLURM=1 (CI sets it),
which turns that into a failure. The workflow runs in a subprocess under an outer timeout that sends
SIGINT first, so a hung status query cancels its SLURM jobs instead of leaving them queued.
"""

import os
import re
import signal
import subprocess

import pandas as pd
import pytest
from conftest import REPO
from test_workflow import SNAKEMAKE, make_project

from segfly.io import read_image

SHEET = "scene\tsurvey\tsynthetic\tseed\tsplit\tseason\tenvironment\ntiny_rgb\t\trgb\t3\ttrain\tspring\turban\n"
TIMEOUT_S = 600  # a guard against a hung cluster, not a speed bound: 1-5 min, more on a loaded machine


@pytest.fixture(scope="module")
def slurm():
    started = subprocess.run(["bash", str(REPO / "tests" / "slurm" / "start_slurm.sh")], capture_output=True, text=True)
    if started.returncode != 0:
        if os.environ.get("SEGFLY_REQUIRE_SLURM") == "1":
            pytest.fail(f"could not start SLURM: {started.stderr[-2000:]}")
        pytest.skip(f"no SLURM here: {started.stderr.strip()[-300:]}")
    partition = subprocess.run(["sinfo", "-h", "-o", "%P"], capture_output=True, text=True).stdout.split()[0]
    return partition.rstrip("*")


def run_with_sigint_timeout(command, timeout_s):
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        output, _ = process.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGINT)  # snakemake cancels its SLURM jobs on SIGINT
        try:
            output, _ = process.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            process.kill()
            output, _ = process.communicate()
        pytest.fail(f"the SLURM run took over {timeout_s} s:\n{output[-4000:]}")
    return process.returncode, output


@pytest.mark.slow
def test_one_scene_and_altitude_through_slurm(slurm, tmp_path):
    root = make_project(tmp_path / "project", sheet=SHEET)
    target = "results/tiny_rgb/labels/rgb/40m"
    command = SNAKEMAKE + [
        "--directory",
        str(root),
        "--profile",
        str(REPO / "profiles" / "slurm"),
        target,
        # The CI cluster: no slurmdbd (sacct has no records), two cores, its own partition.
        "--slurm-status-command",
        "squeue",
        "--slurm-init-seconds-before-status-checks",
        "2",
        "--default-resources",
        f"slurm_partition={slurm}",
        "mem_mb=2000",
        "runtime=30",
        "--max-threads",
        str(os.cpu_count()),
        "--latency-wait",
        "5",
        "--retries",
        "0",
    ]
    code, output = run_with_sigint_timeout(command, TIMEOUT_S)
    assert code == 0, output[-4000:]
    submitted = re.findall(r"has been submitted with SLURM jobid (\d+)", output)
    steps = re.search(r"(\d+) of (\d+) steps \(100%\) done", output)
    assert steps and len(set(submitted)) == int(steps.group(2)) > 5, output[-2000:]  # every job went through sbatch

    frames = pd.read_parquet(root / "results" / "tiny_rgb" / "frames.parquet")
    rendered = sorted((root / target).glob("*.png"))
    ids = {p.stem for p in rendered}
    assert ids == set(frames[frames.modality == "rgb"].frame_id), (len(ids), len(frames))
    label = read_image(rendered[0], grayscale=True)
    assert label.shape == (240, 320) and 0 < (label > 0).mean() <= 1
    assert (root / "logs" / "render" / "tiny_rgb" / "rgb_40m.log").stat().st_size > 0
