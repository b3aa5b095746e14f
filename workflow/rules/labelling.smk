# The labelling loop of a real scene (survey folder or DJI folder; segfly.labels.labelling). A first run writes
# the annotation list and the labelling pack, builds everything that needs no label (ingest, previews,
# reconstruction, source selection) and stops the scene's label targets at accept_labels with one message:
# how many frames, which file lists them, where the labels go, then rerun. With -k the other scenes go on.
# Labels are read here only, so adding or fixing one reruns this scene's lifting, rendering, evaluation
# and export, never its reconstruction.


rule labelling_pack:
    """The images of the annotation list (linked), where each label goes, and the class legend."""
    input:
        frames="results/{scene}/frames.parquet",
        listing="results/{scene}/sources/annotation_list.parquet",
    output:
        directory("results/{scene}/sources/to_label"),
    log:
        "logs/labelling_pack/{scene}.log",
    wildcard_constraints:
        scene=REAL_SCENES,
    conda:
        CONDA_ENV
    params:
        labels_dir=lambda wc: given_labels_dir(wc.scene),
        taxonomy=config["taxonomy"],
    script:
        "../scripts/labelling_pack.py"


rule accept_labels:
    """Every given manual label, checked and as class ids at the image's full size (results/<scene>/manual/,
    labels.parquet: source or held out); stops the scene while a listed frame has none, unless its labels come
    from a classified cloud (semantic.source: cloud): then none is needed and every given one is held out."""
    input:
        frames="results/{scene}/frames.parquet",
        listing="results/{scene}/sources/annotation_list.parquet",
        pack="results/{scene}/sources/to_label",
        labels=given_labels,
    output:
        directory("results/{scene}/manual"),
    log:
        "logs/accept_labels/{scene}.log",
    wildcard_constraints:
        scene=REAL_SCENES,
    conda:
        CONDA_ENV
    resources:
        mem_mb=2000,
    params:
        labels_dir=lambda wc: given_labels_dir(wc.scene),
        listing_csv="results/{scene}/sources/annotation_list.csv",
        taxonomy=config["taxonomy"],
        lifted=lambda wc: scene_plan(wc.scene).labels == "lifting",
    script:
        "../scripts/accept_labels.py"


rule evaluate_held_out:
    """Pseudo labels of the labelled frames beyond the annotation list against their manual labels."""
    input:
        manual="results/{scene}/manual",
        rendered=rendered_targets,
    output:
        directory("results/{scene}/held_out"),
    log:
        "logs/evaluate_held_out/{scene}.log",
    wildcard_constraints:
        scene=REAL_SCENES,
    conda:
        CONDA_ENV
    resources:
        mem_mb=2000,
    params:
        rendered_dir="results/{scene}/labels",
        taxonomy=config["taxonomy"],
    script:
        "../scripts/evaluate_held_out.py"


rule held_out_summary:
    """Every real scene's held-out scores in one table (results/evaluation/held_out.{parquet,md})."""
    input:
        expand("results/{scene}/held_out", scene=REAL.index),
    output:
        "results/evaluation/held_out.parquet",
        "results/evaluation/held_out.md",
    log:
        "logs/held_out_summary.log",
    conda:
        CONDA_ENV
    script:
        "../scripts/held_out_summary.py"


rule scene_summary:
    """A real scene's products gathered (its layout is known once its manifest is): per modality and altitude
    the frames, manual labels, pseudo labels' labelled share and held-out accuracy (summary.md, .parquet)."""
    input:
        unpack(scene_products),
        frames="results/{scene}/frames.parquet",
        manual="results/{scene}/manual",
    output:
        "results/{scene}/summary.md",
        "results/{scene}/summary.parquet",
    log:
        "logs/scene_summary/{scene}.log",
    wildcard_constraints:
        scene=REAL_SCENES,
    conda:
        CONDA_ENV
    script:
        "../scripts/scene_summary.py"
