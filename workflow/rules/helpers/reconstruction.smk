# Input functions and settings of the rules in reconstruction.smk (included there).
from segfly.project.resources import modality_frames, mvs_mem_mb
from segfly.recon.mvs_settings import MvsSettings

# The gates a stage checks itself against to retry once with what segfly can change (reconstruction.heal).
HEALING_GATES = config["reconstruction"]["gates"] if config["reconstruction"]["heal"] else None


def reference_cloud(wildcards):
    """Input function: the other tool's cloud the scene's is compared with (reconstruction.reference)."""
    return config["reconstruction"]["reference"][wildcards.scene]["cloud"]


def scene_gates(wildcards):
    """Input function: the gate of each modality the scene reconstructs."""
    plan = scene_plan(wildcards.scene)
    return [f"results/{wildcards.scene}/reconstruction/{m}/gate.yaml" for m in plan.reconstructed]
