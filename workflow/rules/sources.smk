# Paper step 1, source selection: the frames a person labels (and, on synthetic scenes, their labels).


checkpoint select_sources:
    """The frames a person labels (annotation_list.parquet/.csv): per ground cell the source-altitude RGB frame
    nearest its centre (segfly.labels.select), and the coverage they reach (coverage.md)."""
    input:
        frames="results/{scene}/frames.parquet",
        gate=reconstruction_gate("base"),
        points=geometry("points"),
        cameras=geometry("cameras"),
    output:
        listing="results/{scene}/sources/annotation_list.parquet",
        csv="results/{scene}/sources/annotation_list.csv",
        coverage="results/{scene}/sources/coverage.md",
        coverage_table="results/{scene}/sources/coverage.parquet",
    log:
        "logs/select_sources/{scene}.log",
    conda:
        CONDA_ENV
    resources:
        mem_mb=3000,
    params:
        cell_m=config["sources"]["cell_m"],
        altitude_m=config["sources"]["altitude_m"],
        cells_over=config["sources"]["cells_over"],
        needs=lambda wc: "" if scene_plan(wc.scene).labels else scene_plan(wc.scene).needs(wc.scene),
    script:
        "../scripts/select_sources.py"


rule annotate_synthetic:
    """Stands in for the person labelling one selected frame: copies its truth label. A script: as a local `run:`
    rule each job was spawned as a Snakemake process, slower and one at a time
    (docs/decisions/0006-files-and-jobs.md)."""
    input:
        survey=survey_folder,
        listing="results/{scene}/sources/annotation_list.parquet",
    output:
        "resources/annotations/{scene}/{frame}.png",
    log:
        "logs/annotate/{scene}/{frame}.log",
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    group:
        "annotate"
    conda:
        CONDA_ENV
    script:
        "../scripts/annotate.py"
