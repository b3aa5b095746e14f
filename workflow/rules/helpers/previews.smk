# Input functions and settings of the rules in previews.smk (included there).
def preview_labels(wildcards):
    """The label files a person gave a real scene, as previews' input: adding or editing one rebuilds the
    previews (not the manifest); none where the workflow makes the labels (classified cloud renders, truth)."""
    scene = wildcards.scene
    if scene in SYNTHETIC.index or scene in SYNTHETIC_DJI.index or scene in CLOUD_MANUAL:
        return {}
    return {"labels": given_labels(wildcards)}
