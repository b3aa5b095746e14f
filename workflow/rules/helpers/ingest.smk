# Input functions and settings of the rules in ingest.smk (included there).
def survey_inputs(wildcards):
    """A generated (synthetic, DJI) survey is one directory target; a real one is tracked by its tables (its
    labels are read by accept_labels, so a label edit never reruns ingest nor what follows from the manifest)."""
    root = survey_dir(wildcards)
    if wildcards.scene in SYNTHETIC.index or wildcards.scene in DJI.index:
        return {"survey": root}
    return {"tables": [f"{root}/{name}" for name in ("survey.yaml", "cameras.yaml", "poses.csv")]}


def sheet_column(column):
    """Param function of the job's scene's ``column`` in the scene sheet (split, season, environment)."""

    def of_scene(wildcards):
        return SCENES.loc[wildcards.scene, column]

    return of_scene


def dji_folder(wildcards):
    """Input function: the scene's folder of DJI images (the sheet's dji column)."""
    return DJI.loc[wildcards.scene, "dji"]
