# Input functions and settings of the rules in classified.smk (included there).
CLASSIFIED_SCENES = one_of(CLASSIFIED)  # wildcard constraint of their rules


def classified_source_survey(wildcards):
    """Input function: the survey of the scene whose semantic cloud labels this one (its world frame), if any."""
    other = SEMANTIC["clouds"][wildcards.scene].get("scene")
    return {"source_survey": survey_folder_of(other)} if other else {}


def classified_settings(wildcards):
    """Param function: the job's scene's classified-cloud settings (classified_source)."""
    return classified_source(wildcards.scene)


def classified_path(wildcards):
    """Input function: the job's scene's classified cloud file."""
    return classified_source(wildcards.scene)["path"]
