# Input functions and settings of the rules in export.smk (included there).
from segfly.dataset.layout import CLASS_FILES, index_names

EXPORT_DIRS = {"RGB": "rgb", "thermal": "thermal"}


def export_inputs(wildcards):
    """Rendered labels (and, for registered thermal scenes, RGB_aligned) of one scene and modality."""
    modality = EXPORT_DIRS[wildcards.mdir]
    _, altitudes = scene_layout(wildcards.scene)
    inputs = {
        "rendered": expand(
            "results/{scene}/labels/{modality}/{alt}m", scene=wildcards.scene, modality=modality, alt=altitudes
        )
    }
    if modality == "thermal" and registers(wildcards.scene):
        inputs["aligned"] = expand(
            "results/{scene}/registration/rgb_aligned/{alt}m", scene=wildcards.scene, alt=altitudes
        )
    # The gates of the geometry the labels came from: the export marks frames of a poor one (accept_poor).
    inputs["gates"] = [
        g
        for g in (
            reconstruction_gate("base")(wildcards),
            modality == "thermal" and registers(wildcards.scene) and reconstruction_gate("thermal")(wildcards),
        )
        if g
    ]
    return inputs


def export_dirs(scenes=None):
    """results/dataset/<RGB|thermal>/<scene> of every modality each scene (default: all) has; for a real
    scene only inside an input function (its layout comes from its manifest)."""
    return [
        f"results/dataset/{mdir}/{scene}"
        for scene in (CORE.index if scenes is None else scenes)
        for mdir, modality in EXPORT_DIRS.items()
        if modality in scene_layout(scene)[0]
    ]


def export_tables():
    """Each export's rows (results/<scene>/export/<RGB|thermal>.parquet), out of the published tree."""
    return [f"results/{Path(d).name}/export/{Path(d).parent.name}.parquet" for d in export_dirs()]


def export_targets():
    clouds = expand("results/dataset/pointclouds/{scene}.ply", scene=CORE.index)
    return export_dirs(SYNTHETIC.index) + clouds + (["results/dataset/statistics"] if len(CORE) else [])


# Each modality gets an index per split of the sheet, <RGB|thermal>-<split>.parquet at the dataset's root (no
# rows where no scene of that split has the modality): the outputs of dataset_statistics must be known before
# a real scene's manifest says which modalities it has.
DATASET_SPLITS = sorted(set(SCENES.split))
DATASET_METADATA = expand("results/dataset/{name}", name=index_names(DATASET_SPLITS) + list(CLASS_FILES))
