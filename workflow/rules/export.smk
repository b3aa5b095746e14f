# The dataset in SegFly's published layout (results/dataset/), its manifests and statistics.
# Per scene and modality, so a label edit re-exports that scene only; the dataset-wide tables follow.


include: "helpers/export.smk"


rule export_frames:
    """Images, SegFly labels (manual where given) and RGB_aligned of one scene and modality."""
    input:
        unpack(export_inputs),
        frames="results/{scene}/frames.parquet",
        listing="results/{scene}/sources/annotation_list.parquet",
        labels=manual_labels,
    output:
        folder=directory("results/dataset/{mdir}/{scene}"),
        table="results/{scene}/export/{mdir}.parquet",
    log:
        "logs/export/{scene}_{mdir}.log",
    benchmark:
        "benchmarks/export/{scene}_{mdir}.tsv"
    conda:
        CONDA_ENV
    threads: job_threads(2)  # frames exported in parallel (segfly.base.parallel): one frame's label and RGB_aligned per worker
    resources:
        mem_mb=lambda wc, threads: 1500 + 500 * threads,
        runtime=30,
    params:
        modality=lambda wc: EXPORT_DIRS[wc.mdir],
        labels_dir=labels_dir,
        taxonomy=config["taxonomy"],
    script:
        "../scripts/export_frames.py"


rule export_cloud:
    """The semantic point cloud with SegFly class ids."""
    input:
        semantic_cloud,
    output:
        "results/dataset/pointclouds/{scene}.ply",
    log:
        "logs/export/{scene}_cloud.log",
    conda:
        CONDA_ENV
    params:
        taxonomy=config["taxonomy"],
    script:
        "../scripts/export_cloud.py"


rule dataset_statistics:
    """The dataset card (README.md), the index per modality and split that Hugging Face datasets loads, the class
    names and colours (id2label.json, palette.json); frames.parquet, split lists, class frequencies, sample
    counts, thermal mean/std."""
    input:
        frames=expand("results/{scene}/frames.parquet", scene=CORE.index),
        exports=lambda wc: export_dirs(),
        tables=lambda wc: export_tables(),
    output:
        statistics=report(
            directory("results/dataset/statistics"),
            patterns=["{name}.html", "{name}.png"],
            caption="../report/statistics.rst",
            category="Dataset",
        ),
        metadata=DATASET_METADATA,
        card="results/dataset/README.md",
    log:
        "logs/export/statistics.log",
    benchmark:
        "benchmarks/export/statistics.tsv"
    conda:
        CONDA_ENV
    resources:
        mem_mb=2000,
        runtime=30,
    params:
        taxonomy=config["taxonomy"],
        splits=DATASET_SPLITS,
    script:
        "../scripts/dataset_statistics.py"


rule publish:
    """The Hub-ready copy of the dataset (not in all): Parquet shards per config and split with the images
    embedded, the card, id2label.json, palette.json and croissant.json; what an upload would send."""
    input:
        card="results/dataset/README.md",
        metadata=DATASET_METADATA,
        exports=lambda wc: export_dirs(),
    output:
        directory("results/publish"),
    log:
        "logs/export/publish.log",
    benchmark:
        "benchmarks/export/publish.tsv"
    conda:
        CONDA_ENV
    resources:
        mem_mb=3000,
        runtime=60,
    params:
        name=config["publish"]["name"],
    script:
        "../scripts/publish.py"
