# segfly: aerial RGB / RGB-thermal segmentation datasets by the 2D-3D-2D paradigm.
# Usage: snakemake -j2 all   (the default config builds two synthetic scenes; see README.md and docs/quickstart.md)
import os

from snakemake.utils import min_version

min_version("8.0")
# Each job's numpy does its linear algebra on one thread: the jobs spread their work over processes (frame workers,
# jobs side by side), and OpenBLAS's own threads, one per core in every process, spun against them
# (docs/decisions/0039-mvs-cost-one-blas-thread-no-normals-thinned-thermal-views.md). The jobs inherit it.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


configfile: "config/config.yaml"


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/synth.smk"
include: "workflow/rules/ingest.smk"
include: "workflow/rules/previews.smk"
include: "workflow/rules/reconstruction.smk"
include: "workflow/rules/oracle.smk"
include: "workflow/rules/sources.smk"
include: "workflow/rules/lift.smk"
include: "workflow/rules/render.smk"
include: "workflow/rules/confidence.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/classified.smk"
include: "workflow/rules/selfcheck.smk"
include: "workflow/rules/labelling.smk"
include: "workflow/rules/registration.smk"
include: "workflow/rules/export.smk"
include: "workflow/rules/firefly.smk"


rule all:
    default_target: True
    input:
        all_targets(),
