# Pictures of each scene: flight plan, sample frames, colour previews of the manual labels.


include: "helpers/previews.smk"


rule previews:
    input:
        unpack(preview_labels),
        frames="results/{scene}/frames.parquet",
    output:
        report(
            directory("results/{scene}/previews"),
            patterns=["{name}.png", "{name}.jpg"],
            caption="../report/previews.rst",
            category="Scenes",
            subcategory="{scene}",
        ),
    log:
        "logs/previews/{scene}.log",
    conda:
        CONDA_ENV
    params:
        labels_dir=lambda wc: given_labels_dir(wc.scene) if preview_labels(wc) else "",
        taxonomy=config["taxonomy"],
        frames_per_altitude=config["previews"]["frames_per_altitude"],
    script:
        "../scripts/previews.py"
