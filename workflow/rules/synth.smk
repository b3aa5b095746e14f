# The embedded default data source: synthetic surveys with held-out truth.


include: "helpers/synth.smk"


rule synth_survey:
    output:
        directory(f"{SYNTHETIC_ROOT}/{{scene}}"),
    log:
        "logs/synth/{scene}.log",
    benchmark:
        "benchmarks/synth/{scene}.tsv"
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    conda:
        CONDA_ENV
    threads: job_threads(8)
    resources:
        mem_mb=lambda wc, threads: synth_mem_mb(synth_settings(wc), threads),
        runtime=lambda wc: 10 + synth_frame_count(wc) // 60,
    params:
        settings=synth_settings,
        taxonomy=config["taxonomy"],
    script:
        "../scripts/synth_survey.py"


rule synth_check:
    """Ground-truth panels and cross-view consistency of a synthetic survey (reads truth/)."""
    input:
        survey=survey_dir,
        frames="results/{scene}/frames.parquet",
    output:
        directory("results/{scene}/synth_check"),
    log:
        "logs/synth_check/{scene}.log",
    conda:
        CONDA_ENV
    params:
        taxonomy=config["taxonomy"],
        frames_per_altitude=config["previews"]["frames_per_altitude"],
    script:
        "../scripts/synth_check.py"


rule synth_dji:
    """A synthetic scene of format dji: written as a DJI Mavic 3 Thermal folder (_W/_T JPEG pairs with EXIF GPS
    and DJI XMP) for ingest_dji, its truth (labels, depth, true poses, world) beside the folder."""
    output:
        images=directory(f"{SYNTHETIC_DJI_ROOT}/{{scene}}"),
        truth=directory(f"{SYNTHETIC_DJI_ROOT}/{{scene}}_truth"),
    log:
        "logs/synth_dji/{scene}.log",
    benchmark:
        "benchmarks/synth_dji/{scene}.tsv"
    wildcard_constraints:
        scene=SYNTHETIC_DJI_SCENES,
    conda:
        CONDA_ENV
    threads: job_threads(8)
    resources:
        mem_mb=lambda wc, threads: synth_mem_mb(synth_settings(wc), threads),
        runtime=lambda wc: 10 + synth_frame_count(wc) // 60,
    params:
        settings=synth_settings,
        taxonomy=config["taxonomy"],
    script:
        "../scripts/synth_dji.py"
