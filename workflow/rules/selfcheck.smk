# Leave-one-source-out self-check (segfly.render.confidence.selfcheck): every lifted scene's label accuracy estimated from its
# manual labels alone, with an interval over the held-out sources; real scenes too (no truth needed).


include: "helpers/selfcheck.smk"


rule selfcheck:
    """Lift all sources but one (exactly: its votes subtracted), render into it as the render rule does, score
    against its manual label; per scene the pooled accuracy / FWmIoU with a bootstrap interval over frames, and
    the accuracy of all pixels by the rendered non-source RGB frames' labelled share."""
    input:
        frames="results/{scene}/frames.parquet",
        gate=reconstruction_gate("base"),
        points=geometry("points"),
        visibility=geometry("visibility"),
        poses=geometry("poses"),
        cameras=geometry("cameras"),
        listing="results/{scene}/sources/annotation_list.parquet",
        labels=manual_labels,
        rendered=rendered_rgb,
    output:
        summary="results/{scene}/selfcheck/selfcheck.parquet",
        summary_md="results/{scene}/selfcheck/selfcheck.md",
        frames="results/{scene}/selfcheck/frames.parquet",
        frames_md="results/{scene}/selfcheck/frames.md",
        html=report(
            "results/{scene}/selfcheck/selfcheck.html",
            caption="../report/selfcheck.rst",
            category="Evaluation",
            subcategory="{scene}",
        ),
    log:
        "logs/selfcheck/{scene}.log",
    benchmark:
        "benchmarks/selfcheck/{scene}.tsv"
    wildcard_constraints:
        scene=one_of(SELFCHECK_SCENES),
    conda:
        CONDA_ENV
    threads: job_threads(2)
    resources:
        mem_mb=lambda wc, threads: 5000 + 1000 * threads,
        runtime=30,
    params:
        labels_dir=labels_dir,
        lift=LIFT_SETTINGS,
        prior=config["lift"]["class_prior"],
        correspondences=geometry_correspondences,
        render=config["render"],
        settings=SELFCHECK,
        taxonomy=config["taxonomy"],
    script:
        "../scripts/selfcheck.py"


rule selfcheck_summary:
    """Every scene's self-check beside what it estimates: a synthetic scene's true accuracy of its non-source
    RGB frames, a real scene's held-out manual labels (where frames beyond the list are labelled)."""
    input:
        selfchecks=lambda wc: expand("results/{scene}/selfcheck/selfcheck.parquet", scene=selfchecked()),
        evaluations=expand("results/{scene}/evaluation", scene=[s for s in SELFCHECK_SCENES if s in SYNTHETIC.index]),
        held_out=lambda wc: expand("results/{scene}/held_out", scene=[s for s in selfchecked() if s in REAL.index]),
    output:
        table="results/evaluation/selfcheck.parquet",
        md="results/evaluation/selfcheck.md",
        html=report(
            "results/evaluation/selfcheck.html", caption="../report/selfcheck_summary.rst", category="Evaluation"
        ),
    log:
        "logs/selfcheck_summary.log",
    conda:
        CONDA_ENV
    script:
        "../scripts/selfcheck_summary.py"
