# Input functions and settings of the rules in firefly.smk (included there).
FIREFLY_ENV = "../../envs/firefly.yaml"


FIREFLY_DATASET = {"statistics": "results/dataset/statistics", "metadata": DATASET_METADATA}


def firefly_dataset(wildcards, input):
    """The exported dataset's folder, which the stages train on: the one holding its statistics."""
    return os.path.dirname(input.statistics)


# A GPU for full runs (the SLURM profile names the partition); smoke and cpu runs are CPU-only.
def firefly_on_cpu(wildcards):
    return wildcards.run == "smoke" or wildcards.run.startswith("cpu")


FIREFLY_RESOURCES = {
    "gpu": lambda wc: 0 if firefly_on_cpu(wc) else 1,
    "mem_mb": lambda wc: 4000 if firefly_on_cpu(wc) else 64000,
    "runtime": lambda wc: 30 if firefly_on_cpu(wc) else 1440,
}


# cpu runs: one thread a job, so that `-j2` trains two stages (or seeds) at once on two cores
FIREFLY_THREADS = lambda wc: 1 if wc.run.startswith("cpu") else 4


FIREFLY_CPU_SEEDS = config["firefly"].get("cpu", {}).get("seeds", [0, 1])


FIREFLY_CPU_ENCODER = "results/firefly/cpu/encoder"


def firefly_settings(wildcards):
    """The firefly section as the stage reads it; the run names its overrides (FireflyConfig.from_workflow)."""
    return {"section": config["firefly"], "run": wildcards.run}


def firefly_run_value(run, key):
    """A firefly setting as ``run`` sees it: firefly.smoke / firefly.cpu over the section."""
    base = run.partition("-seed")[0]
    return config["firefly"].get(base, {}).get(key, config["firefly"][key])


def firefly_encoder(wildcards):
    """The stand-in encoder a cpu run builds on (its model.pt names encoder.pt in it); none otherwise."""
    return FIREFLY_CPU_ENCODER if wildcards.run.startswith("cpu") else []


def firefly_thermal_stage(wildcards):
    """The pipeline stage of finetune_firefly_thermal: the fusion variant or a thermal regime."""
    return "fusion" if wildcards.regime == "fusion" else "thermal"


def firefly_thermal_start(wildcards):
    """Stage (iii) starts from stage (ii) (adapted, fusion) or from the RGB model (scratch, pretrained)."""
    if wildcards.regime in ("adapted", "fusion"):
        return f"results/firefly/{wildcards.run}/adapt"
    return f"results/firefly/{wildcards.run}/rgb_pseudo"


def firefly_thermal_models(wildcards):
    fusion = firefly_run_value(wildcards.run, "fusion")
    regimes = list(config["firefly"]["thermal_regimes"]) + (["fusion"] if fusion else [])
    return expand("results/firefly/{run}/thermal_{regime}", run=wildcards.run, regime=regimes)


def firefly_targets():
    return ["results/firefly/full/evaluation"] if config["firefly"]["enabled"] else []
