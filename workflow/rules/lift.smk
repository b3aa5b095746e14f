# Paper step 2, 2D to 3D: the labelled frames lifted onto the point cloud.


rule lift_labels:
    """The semantic cloud (semantic.ply): each point's majority vote of the labelled source frames that see
    it (through the reconstruction's correspondences or a z-buffer test, lift.visibility; ties by the class
    prior, unvoted points by kNN; segfly.labels.lift), and the lifting's figures (lift_stats.md)."""
    input:
        frames="results/{scene}/frames.parquet",
        gate=reconstruction_gate("base"),
        points=geometry("points"),
        visibility=geometry("visibility"),
        poses=geometry("poses"),
        cameras=geometry("cameras"),
        listing="results/{scene}/sources/annotation_list.parquet",
        labels=manual_labels,
        survey=survey_folder,
    output:
        cloud="results/{scene}/semantic/semantic.ply",
        stats="results/{scene}/semantic/lift_stats.md",
        stats_table="results/{scene}/semantic/lift_stats.parquet",
    log:
        "logs/lift/{scene}.log",
    benchmark:
        "benchmarks/lift/{scene}.tsv"
    conda:
        CONDA_ENV
    threads: job_threads(2)
    resources:
        mem_mb=6000,
        runtime=30,
    params:
        labels_dir=labels_dir,
        settings=LIFT_SETTINGS,
        prior=config["lift"]["class_prior"],
        correspondences=geometry_correspondences,
        taxonomy=config["taxonomy"],
    script:
        "../scripts/lift_labels.py"
