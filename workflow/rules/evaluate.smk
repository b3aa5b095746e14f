# Scoring the transfer on synthetic scenes, and every scene's figures in one summary.


include: "helpers/evaluate.smk"


rule evaluate_scene:
    """One synthetic scene's scores (evaluation/): lifted and rendered labels against the truth, the
    frames-vs-accuracy trade-off, the resolution study and the ablations, tables and figures for the report."""
    input:
        unpack(oracle_comparison),
        unpack(registered_thermal),
        frames="results/{scene}/frames.parquet",
        cloud=semantic_cloud,
        poses=geometry("poses"),
        cameras=geometry("cameras"),
        visibility=geometry("visibility"),
        truth_labels="results/{scene}/semantic/truth_labels.npy",
        listing="results/{scene}/sources/annotation_list.parquet",
        labels=manual_labels,
        rendered=rendered_targets,
        survey=survey_folder,
    output:
        report(
            directory("results/{scene}/evaluation"),
            patterns=["{name}.html", "{name}.jpg"],
            caption="../report/evaluation.rst",
            category="Evaluation",
            subcategory="{scene}",
        ),
    log:
        "logs/evaluate/{scene}.log",
    benchmark:
        "benchmarks/evaluate/{scene}.tsv"
    conda:
        CONDA_ENV
    resources:
        mem_mb=6000,
        runtime=30,
    params:
        labels_dir=labels_dir,
        labels_root=rendered_root,
        lift=LIFT_SETTINGS,
        prior=config["lift"]["class_prior"],
        correspondences=geometry_correspondences,
        render=config["render"],
        tradeoff_fractions=config["evaluation"]["tradeoff_fractions"],
        tradeoff_frames=config["evaluation"]["tradeoff_frames"],
        ablation_scales=config["evaluation"]["ablation_scales"],
        ablation_frames=config["evaluation"]["ablation_frames"],
        taxonomy=config["taxonomy"],
    script:
        "../scripts/evaluate_scene.py"


use rule evaluate_scene as rendering_ablation_scene with:
    output:
        directory("results/{scene}/ablation"),
    log:
        "logs/ablation/{scene}.log",
    benchmark:
        "benchmarks/ablation/{scene}.tsv"
    params:
        ablation_scales=config["evaluation"]["ablation_target_scales"],
        ablation_only=True,


rule rendering_ablation:
    """The rendering ablation (Table 4) at evaluation.ablation_target_scales, 4000 px included: outside `all`
    (`snakemake -j2 rendering_ablation`), as it cost the demo's evaluation two thirds of its time."""
    input:
        expand("results/{scene}/ablation", scene=SYNTHETIC.index),


rule evaluation_summary:
    """All scenes' label transfer, geometry comparison and reconstruction quality in one place."""
    input:
        evaluations=expand("results/{scene}/evaluation", scene=SYNTHETIC.index),
        reconstructions=reconstruction_tables(),
        registrations=registration_evaluations(),
    output:
        "results/evaluation/transfer.md",
        "results/evaluation/transfer.parquet",
        html=report("results/evaluation/summary.html", caption="../report/summary.rst", category="Evaluation"),
    log:
        "logs/evaluation_summary.log",
    conda:
        CONDA_ENV
    script:
        "../scripts/evaluation_summary.py"
