# Input functions and settings of the rules in synth.smk (included there).
from segfly.project.resources import synth_mem_mb


def synth_settings(wildcards):
    """Param function: synth_settings_of the job's scene."""
    return synth_settings_of(wildcards.scene)


def synth_frame_count(wildcards):
    """Frames a synthetic scene will have (for resources): the generator's own flight plan, nothing rendered."""
    return SynthConfig.from_dict(synth_settings(wildcards)).frame_count()
