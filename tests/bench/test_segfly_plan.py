"""The SegFly-sized plan bench (segfly.bench.plan): the dry run's jobs read back, on a small sheet."""

from segfly.bench.plan import bench_plan, planned_jobs

DRY_RUN = """Building DAG of jobs...
[Fri Dec 25 13:40:31 2026]
rule sfm:
    input: results/s12/frames.parquet
    wildcards: scene=s12, modality=rgb
    threads: 16
    resources: tmpdir=/tmp, mem_mb=1500, mem=1.5 GB, mem_mib=1431, slurm_partition=batch, runtime=240

[Fri Dec 25 13:40:31 2026]
checkpoint select_sources:
    input: results/s12/frames.parquet
    resources: tmpdir=/tmp, mem_mb=3000, runtime=30

[Fri Dec 25 13:40:31 2026]
localrule all:
    input: results/frames.parquet
    jobid: 0
    resources: tmpdir=/tmp
Job stats:
"""


def test_the_dry_runs_jobs_are_read_with_their_threads_memory_and_time():
    jobs = planned_jobs(DRY_RUN)
    assert jobs.to_dict("records") == [
        dict(rule="sfm", threads=16, mem_mb=1500, runtime_min=240),
        dict(rule="select_sources", threads=1, mem_mb=3000, runtime_min=30),
    ]


def test_a_small_sheet_is_planned_whole_on_the_slurm_profile():
    """Two synthetic scenes of about 200 frames: every scene's SfM and MVS per modality are planned with the SLURM
    profile's 16 threads, MVS sized from the flight plan (more than its 2 GB floor) before anything exists."""
    figures = bench_plan(scenes=2, frames=200)
    assert figures["frames"] >= 400 and figures["jobs"] == sum(figures["jobs_by_rule"].values())
    assert figures["jobs_by_rule"]["sfm"] == 4 and figures["jobs_by_rule"]["mvs"] == 4
    assert figures["largest_mem_mb_by_rule"]["mvs"] > 2000
    assert figures["requested_core_hours"] >= 4 * 16 * 240 / 60  # SfM alone: 4 jobs x 16 threads x 4 h
    assert 0 < figures["dry_run_s"] and 0 < figures["dry_run_peak_rss_mb"]
