# Per-pixel confidence of the pseudo labels (segfly.render.confidence.model): written beside every rendered label by
# render_labels from config/confidence.yaml; scored here on the synthetic scenes, and refitted on demand.


rule confidence_samples:
    """Features and correctness of sampled labelled pixels of one synthetic scene and modality (the fit's data):
    frames spread over the non-source ones, rendered with the renderer's trace."""
    input:
        frames="results/{scene}/frames.parquet",
        cloud=semantic_cloud,
        poses=view_geometry("poses"),
        cameras=view_geometry("cameras"),
        listing="results/{scene}/sources/annotation_list.parquet",
        survey=survey_folder,
    output:
        "results/{scene}/confidence/samples_{modality}.parquet",
    log:
        "logs/confidence/{scene}_{modality}_samples.log",
    wildcard_constraints:
        scene=one_of(SYNTHETIC.index),
    conda:
        CONDA_ENV
    threads: job_threads(2)
    resources:
        mem_mb=lambda wc, input, threads: render_mem_mb(
            input.frames, wc.modality, input.cloud, threads, planned_scene(wc.scene)
        ),
        runtime=30,
    params:
        settings=lookup(dpath="render/{modality}", within=config),
        fit=config["confidence"],
        taxonomy=config["taxonomy"],
    script:
        "../scripts/confidence_samples.py"


rule confidence_fit:
    """A confidence table fitted on the synthetic scenes' samples (results/confidence/confidence.yaml) and the
    comparison of feature groups it was chosen by (fit.md); copy it over config/confidence.yaml to use it.
    Not part of `all`: `snakemake confidence_fit`."""
    input:
        [
            f"results/{scene}/confidence/samples_{modality}.parquet"
            for scene in SYNTHETIC.index
            for modality in scene_layout(scene)[0]
        ],
    output:
        table="results/confidence/confidence.yaml",
        comparison="results/confidence/fit.md",
    log:
        "logs/confidence/fit.log",
    conda:
        CONDA_ENV
    script:
        "../scripts/confidence_fit.py"


rule confidence_evaluation:
    """The stored confidence maps of the synthetic scenes' non-source frames against their truth, per modality:
    reliability (bins: share, accuracy), expected calibration error, accuracy-coverage, and a plot."""
    input:
        frames=expand("results/{scene}/frames.parquet", scene=SYNTHETIC.index),
        listings=expand("results/{scene}/sources/annotation_list.parquet", scene=SYNTHETIC.index),
        rendered=[t for scene in SYNTHETIC.index for t in rendered_of(scene)],
        table=CONFIDENCE_TABLE,
    output:
        calibration="results/evaluation/confidence_calibration.parquet",
        reliability="results/evaluation/confidence_reliability.parquet",
        coverage="results/evaluation/confidence_coverage.parquet",
        calibration_md="results/evaluation/confidence_calibration.md",
        reliability_md="results/evaluation/confidence_reliability.md",
        coverage_md="results/evaluation/confidence_coverage.md",
        plot=report("results/evaluation/confidence.png", caption="../report/confidence.rst", category="Evaluation"),
    log:
        "logs/confidence/evaluation.log",
    conda:
        CONDA_ENV
    threads: job_threads(2)
    resources:
        mem_mb=2000,
        runtime=30,
    params:
        surveys={scene: SCENES.loc[scene, "survey"] for scene in SYNTHETIC.index},
        bins=10,
        taxonomy=config["taxonomy"],
    script:
        "../scripts/confidence_evaluation.py"
