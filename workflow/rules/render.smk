# Paper step 3, 3D to 2D: the semantic cloud rendered into every frame as its pseudo label.

# The confidence model (segfly.render.confidence.model): the project's confidence.table, else the one shipped with segfly.
CONFIDENCE_TABLE = (
    config["confidence"]["table"]
    if os.path.exists(config["confidence"]["table"])
    # this file's checkout (workflow/rules/ -> its root), also where the workflow is used as a module
    else str(Path(workflow.current_basedir).parents[1] / "config" / "confidence.yaml")
)


rule render_labels:
    """Pseudo labels of every frame of one scene, modality and altitude, and their confidence maps
    (confidence/<frame_id>.png, segfly.render.confidence.model, the model of config/confidence.yaml)."""
    input:
        frames="results/{scene}/frames.parquet",
        cloud=semantic_cloud,
        poses=view_geometry("poses"),
        cameras=view_geometry("cameras"),
        confidence=CONFIDENCE_TABLE,
    output:
        directory("results/{scene}/labels/{modality}/{alt}m"),
    log:
        "logs/render/{scene}/{modality}_{alt}m.log",
    benchmark:
        "benchmarks/render/{scene}/{modality}_{alt}m.tsv"
    conda:
        CONDA_ENV
    threads: job_threads(2)  # frames rendered in parallel (segfly.base.parallel)
    resources:
        mem_mb=lambda wc, input, threads: render_mem_mb(
            input.frames, wc.modality, input.cloud, threads, planned_scene(wc.scene)
        ),
        runtime=30,
    params:
        settings=lookup(dpath="render/{modality}", within=config),
        taxonomy=config["taxonomy"],
    script:
        "../scripts/render_labels.py"
