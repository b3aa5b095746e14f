# A classified point cloud as a scene's label source (segfly.labels.classified; config semantic.clouds.<scene>):
# placed on the scene's own reconstruction (its CRS to the survey's world, then ICP) and written as lifting
# writes its semantic cloud. With semantic.source: cloud, rendering takes it as the scene's semantic cloud
# (semantic_cloud in common.smk: no lifting); with manual_labels: true its renders into the RGB frames stand
# in for the scene's manual labels (the annotation list's are lifted, the rest are held out and scored).


include: "helpers/classified.smk"


rule classified_cloud:
    """The scene's classified cloud in its world frame, aligned to its reconstruction, with taxonomy ids."""
    input:
        unpack(classified_source_survey),
        survey=survey_folder,
        points=geometry("points"),
        cloud=classified_path,
    output:
        cloud="results/{scene}/classified/semantic.ply",
        report="results/{scene}/classified/cloud_source.md",
        report_table="results/{scene}/classified/cloud_source.parquet",
    log:
        "logs/classified_cloud/{scene}.log",
    wildcard_constraints:
        scene=CLASSIFIED_SCENES,
    conda:
        CONDA_ENV
    resources:
        mem_mb=4000,
    params:
        source=classified_settings,
        taxonomy=config["taxonomy"],
    script:
        "../scripts/classified_cloud.py"


rule classified_labels:
    """The classified cloud rendered (the four stages) into every RGB frame: a folder of id PNGs, the
    scene's manual labels where semantic.clouds.<scene>.manual_labels is set."""
    input:
        frames="results/{scene}/frames.parquet",
        cloud="results/{scene}/classified/semantic.ply",
        poses=geometry("poses"),
        cameras=geometry("cameras"),
    output:
        directory("results/{scene}/classified/labels"),
    log:
        "logs/classified_labels/{scene}.log",
    wildcard_constraints:
        scene=CLASSIFIED_SCENES,
    conda:
        CONDA_ENV
    threads: job_threads(2)  # frames rendered in parallel (segfly.base.parallel)
    resources:
        mem_mb=lambda wc, input, threads: render_mem_mb(
            input.frames, "rgb", input.cloud, threads, planned_scene(wc.scene)
        ),
        runtime=30,
    params:
        settings=config["render"]["rgb"],
        taxonomy=config["taxonomy"],
    script:
        "../scripts/classified_labels.py"
