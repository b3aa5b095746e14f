# Firefly, the paper's segmentation baseline, trained on the dataset this workflow exports.
# {run}: "full" (the config's firefly settings; in `all` when firefly.enabled), "smoke" (a tiny
# random ViT for a few CPU steps: `snakemake -j2 firefly_smoke`) or "cpu-seed<N>" (firefly.cpu: a
# stand-in encoder pretrained here, every regime at a small size, per seed: `snakemake -j2 firefly_cpu`).
# Stages read the previous stage's folder (model.pt); each folder holds last.pt / best.pt, metrics.csv
# and report.md.


include: "helpers/firefly.smk"


rule pretrain_firefly_encoder:
    """The cpu runs' stand-in for DINOv3: a small ViT pretrained on the RGB train images (masked patch
    reconstruction, no labels), frozen by every stage after it."""
    input:
        **FIREFLY_DATASET,
    output:
        directory(FIREFLY_CPU_ENCODER),
    log:
        "logs/firefly/cpu/encoder.log",
    benchmark:
        "benchmarks/firefly/cpu/encoder.tsv"
    conda:
        FIREFLY_ENV
    threads: 2
    resources:
        gpu=0,
        mem_mb=4000,
        runtime=60,
    params:
        stage="pretrain",
        dataset=firefly_dataset,
        settings={"section": config["firefly"], "run": "cpu"},
        taxonomy=config["taxonomy"],
    script:
        "../scripts/firefly.py"


rule train_firefly_rgb:
    """Stage (i): the RGB head on manual or pseudo labels (the paper's two supervision regimes)."""
    input:
        **FIREFLY_DATASET,
        encoder=firefly_encoder,
    output:
        directory("results/firefly/{run}/rgb_{labels}"),
    log:
        "logs/firefly/{run}/rgb_{labels}.log",
    benchmark:
        "benchmarks/firefly/{run}/rgb_{labels}.tsv"
    conda:
        FIREFLY_ENV
    threads: FIREFLY_THREADS
    resources:
        **FIREFLY_RESOURCES,
    params:
        stage="rgb",
        dataset=firefly_dataset,
        settings=firefly_settings,
        taxonomy=config["taxonomy"],
    script:
        "../scripts/firefly.py"


rule adapt_firefly_rgbt:
    """Stage (ii): Rein aligns thermal to RGB features on registered pairs (no labels)."""
    input:
        **FIREFLY_DATASET,
        previous="results/firefly/{run}/rgb_pseudo",
    output:
        directory("results/firefly/{run}/adapt"),
    log:
        "logs/firefly/{run}/adapt.log",
    benchmark:
        "benchmarks/firefly/{run}/adapt.tsv"
    conda:
        FIREFLY_ENV
    threads: FIREFLY_THREADS
    resources:
        **FIREFLY_RESOURCES,
    params:
        stage="adapt",
        dataset=firefly_dataset,
        settings=firefly_settings,
        taxonomy=config["taxonomy"],
    script:
        "../scripts/firefly.py"


rule finetune_firefly_thermal:
    """Stage (iii) in one of the paper's thermal regimes (scratch, pretrained, adapted), or the fusion variant."""
    input:
        **FIREFLY_DATASET,
        previous=firefly_thermal_start,
    output:
        directory("results/firefly/{run}/thermal_{regime}"),
    log:
        "logs/firefly/{run}/thermal_{regime}.log",
    benchmark:
        "benchmarks/firefly/{run}/thermal_{regime}.tsv"
    conda:
        FIREFLY_ENV
    threads: FIREFLY_THREADS
    resources:
        **FIREFLY_RESOURCES,
    params:
        stage=firefly_thermal_stage,
        dataset=firefly_dataset,
        settings=firefly_settings,
        taxonomy=config["taxonomy"],
    script:
        "../scripts/firefly.py"


rule evaluate_firefly:
    """Tables 5 and 6 on the test split: rgb.{parquet,md}, thermal.{parquet,md}."""
    input:
        **FIREFLY_DATASET,
        rgb=expand("results/firefly/{{run}}/rgb_{labels}", labels=config["firefly"]["rgb_regimes"]),
        thermal=firefly_thermal_models,
    output:
        report(directory("results/firefly/{run}/evaluation"), patterns=["{name}.md"], category="Firefly"),
    log:
        "logs/firefly/{run}/evaluation.log",
    conda:
        FIREFLY_ENV
    threads: FIREFLY_THREADS
    resources:
        **FIREFLY_RESOURCES,
    params:
        stage="evaluate",
        dataset=firefly_dataset,
        settings=firefly_settings,
        taxonomy=config["taxonomy"],
    script:
        "../scripts/firefly.py"


rule firefly_smoke:
    """Every Firefly stage for a few CPU steps with a tiny random ViT on the built dataset."""
    input:
        "results/firefly/smoke/evaluation",


rule firefly_cpu_tables:
    """Tables 5 and 6 over the cpu runs' seeds (mean, spread, majority class) and the paper's directions."""
    input:
        expand("results/firefly/cpu-seed{seed}/evaluation", seed=FIREFLY_CPU_SEEDS),
    output:
        report("results/firefly/cpu/tables.md", category="Firefly"),
    log:
        "logs/firefly/cpu/tables.log",
    conda:
        FIREFLY_ENV
    params:
        seeds=FIREFLY_CPU_SEEDS,
    script:
        "../scripts/firefly_seeds.py"


rule firefly_cpu:
    """Every Firefly regime on the CPU with a stand-in encoder, two seeds (not in `all`)."""
    input:
        "results/firefly/cpu/tables.md",
