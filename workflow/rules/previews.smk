# Pictures of each scene: flight plan, sample frames, colour previews of the manual labels.


rule previews:
    input:
        frames="results/{scene}/frames.parquet",
    output:
        directory("results/{scene}/previews"),
    params:
        taxonomy=config["taxonomy"],
        frames_per_altitude=config["previews"]["frames_per_altitude"],
    conda:
        CONDA_ENV
    log:
        "logs/previews/{scene}.log",
    script:
        "../scripts/previews.py"
