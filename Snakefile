# segfly: aerial RGB / RGB-thermal segmentation datasets by the 2D-3D-2D paradigm.
# Usage: snakemake -j2 all   (the default config builds two synthetic scenes; see README.md and docs/quickstart.md)
from snakemake.utils import min_version

min_version("8.0")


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
