# Survey validation and the frame manifest.


include: "helpers/ingest.smk"


# A checkpoint: a real scene's modalities and altitudes (what it renders and exports) come from its manifest.
checkpoint ingest:
    input:
        unpack(survey_inputs),
    output:
        "results/{scene}/frames.parquet",
    log:
        "logs/ingest/{scene}.log",
    benchmark:
        "benchmarks/ingest/{scene}.tsv"
    conda:
        CONDA_ENV
    threads: job_threads(4)
    resources:
        mem_mb=1000,
        runtime=30,
    params:
        survey=survey_dir,
        taxonomy=config["taxonomy"],
        split=sheet_column("split"),
        season=sheet_column("season"),
        environment=sheet_column("environment"),
        decode_images=config["ingest"]["decode_images"],
    script:
        "../scripts/ingest.py"


rule manifest:
    input:
        expand("results/{scene}/frames.parquet", scene=SCENES.index),
    output:
        frames="results/frames.parquet",
        summary="results/frames_summary.md",
    log:
        "logs/manifest.log",
    conda:
        CONDA_ENV
    script:
        "../scripts/manifest.py"


rule ingest_dji:
    """A folder of DJI images (the scene sheet's dji column) as a survey in segfly's format."""
    input:
        dji_folder,
    output:
        directory(f"{SYNTHETIC_ROOT}/{{scene}}"),
    log:
        "logs/ingest_dji/{scene}.log",
    benchmark:
        "benchmarks/ingest_dji/{scene}.tsv"
    wildcard_constraints:
        scene=DJI_SCENES,
    conda:
        CONDA_ENV
    resources:
        mem_mb=1000,
        runtime=30,
    params:
        cameras=config["ingest"]["cameras"],
    script:
        "../scripts/ingest_dji.py"
