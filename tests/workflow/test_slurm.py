"""The SLURM profile on a real single-node SLURM (tests/slurm/start_slurm.sh starts one as root).

Skipped where no SLURM can be started (not root, no apt), unless SEGFLY_REQUIRE_SLURM=1 (CI sets it),
which turns that into a failure. The workflow runs in a subprocess under an outer timeout that sends
SIGINT first, so a hung status query cancels its SLURM jobs instead of leaving them queued.
"""

import os
import re
import signal
import subprocess

import numpy as np
import pytest
from conftest import REPO, copy_build
from support.projects import SNAKEMAKE

from segfly.base.io import read_image

TIMEOUT_S = 600  # a guard against a hung cluster, not a speed bound: 1-3 min, more on a loaded machine
TARGET = "results/tiny_rgb/labels/rgb/40m"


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
def test_lifting_and_rendering_of_one_scene_through_slurm(slurm, tiny_oracle_build, tmp_path):
    # The built one-scene project, its last two steps (lifting -> rendering: a job that waits for another's output)
    # rerun through sbatch: each SLURM job costs a submission and the plugin's status polling (its interval grows
    # while a job runs), so the whole chain through the cluster would cost minutes without showing more of the profile.
    root = copy_build(tiny_oracle_build, tmp_path / "project")
    command = SNAKEMAKE + [
        "--directory",
        str(root),
        "--workflow-profile",
        str(REPO / "profiles" / "slurm"),
        TARGET,
        "--forcerun",
        "lift_labels",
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
    assert steps and len(set(submitted)) == int(steps.group(2)) == 2, output[-2000:]  # every job went through sbatch

    rendered = sorted((root / TARGET).glob("*.png"))
    local = sorted((tiny_oracle_build / TARGET).glob("*.png"))
    assert [p.name for p in rendered] == [p.name for p in local] and rendered
    for on_slurm, here in zip(rendered, local):  # the same labels as the local build: the job ran the same code
        np.testing.assert_array_equal(read_image(on_slurm, grayscale=True), read_image(here, grayscale=True))
    assert (root / "logs" / "render" / "tiny_rgb" / "rgb_40m.log").stat().st_size > 0
