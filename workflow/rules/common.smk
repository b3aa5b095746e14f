# Configuration, the scene sheet, and the input functions every rule file uses.
import functools
import os
import re
from pathlib import Path

import pandas as pd
from snakemake.exceptions import WorkflowError
from snakemake.logging import logger
from snakemake.utils import validate

from segfly.base.config import ConfigError, check_config
from segfly.project.integrity import rebuild_damaged
from segfly.project.ownership import owned_folders
from segfly.recon.mvs_settings import modality_settings
from segfly.project.scenes import check_with_config, read_scene_sheet
from segfly.inputs.labels_io import label_files
from segfly.project.plan import manifest_layout, plan_scene, synthetic_layout
from segfly.project.resources import PlannedScene, render_mem_mb
from segfly.inputs.survey import load_cameras
from segfly.synth import SynthConfig
from segfly.base.taxonomy import Taxonomy

try:  # every problem named by its key before any job runs; validate then fills in the schema's defaults
    check_config(config, workflow.source_path("../schemas/config.schema.yaml"), workflow.configfiles)
except ConfigError as err:
    raise WorkflowError(str(err)) from None
validate(config, "../schemas/config.schema.yaml")

# Jobs import segfly as an installed package: in .venv the Makefile's editable install; under --sdm conda
# the env files' pip entry `-e ${SEGFLY_SOURCE}` (pip expands the variable): this workflow's checkout, or
# what the caller set (a workflow used as a remote module: git+https://...#egg=segfly).
if isinstance(workflow.current_basedir, os.PathLike):  # a local checkout: the folder holding workflow/
    os.environ.setdefault("SEGFLY_SOURCE", str(Path(workflow.current_basedir).parents[1]))
CONDA_ENV = "../../envs/segfly.yaml"


def job_threads(most):
    """A rule's threads: up to ``most``; on one machine given a job count as well as cores (`-j2` under the default
    profile's `cores: all`) at most the cores over the jobs that can run side by side, because Snakemake 9 then
    starts that many jobs whatever their threads: two 2-thread jobs on 2 cores each ran slower than two 1-thread
    ones (docs/running.md, "Threads of a local run"). The scenes are the DAG's side-by-side chains (SfM, MVS,
    lifting, rendering in turn): one scene keeps the cores for its jobs. On a cluster (its profile's set-threads)
    and with --cores alone (threads counted against the cores) ``most``."""
    cores, jobs = (workflow.global_resources[name].value for name in ("_cores", "_nodes"))
    if workflow.local_exec and cores and jobs:
        return max(1, min(most, cores // max(1, min(jobs, len(SCENES)))))
    return most


SYNTHETIC_ROOT = "resources/surveys"
SYNTHETIC_DJI_ROOT = "resources/dji"  # synthetic scenes written as DJI folders (sheet format: dji), truth beside

try:  # the sheet's columns and rows checked, named by column and row
    SCENES = read_scene_sheet(
        config["scenes"], workflow.source_path("../schemas/scenes.schema.yaml"), SYNTHETIC_ROOT, SYNTHETIC_DJI_ROOT
    )
    for warning in check_with_config(SCENES, config, SYNTHETIC_ROOT, SYNTHETIC_DJI_ROOT):  # taxonomy, folders
        logger.warning(warning)
except ConfigError as err:
    raise WorkflowError(str(err)) from None
if workflow.is_main_process:  # an output damaged after it was written is rebuilt (a cluster job leaves it be)
    for damaged in rebuild_damaged(owned_folders(SCENES, SYNTHETIC_ROOT, SYNTHETIC_DJI_ROOT, outputs_only=True)):
        logger.warning(damaged)
# Synthetic scenes in survey format (their truth inside the survey); those of format dji are DJI folders to the
# workflow (ingest_dji, the labelling loop), their truth beside the folder standing in for the annotator.
SYNTHETIC = SCENES[(SCENES.synthetic != "") & (SCENES.format != "dji")]
SYNTHETIC_DJI = SCENES[SCENES.format == "dji"]
DJI = SCENES[SCENES.dji != ""]


def one_of(names):
    """A wildcard constraint matching exactly these names (none: it matches nothing)."""
    return "|".join(map(re.escape, names)) or "(?!)"


# The workflow's one wildcard_constraints block: what each wildcard may hold, in every rule. A rule for
# one kind of scene narrows `scene` with the named constraints below (SYNTHETIC_SCENES, DJI_SCENES, ...).
wildcard_constraints:
    scene=one_of(SCENES.index),
    modality="rgb|thermal",
    alt=r"\d+",
    mdir="RGB|thermal",
    run=r"full|smoke|cpu-seed\d+",
    labels="manual|pseudo",
    regime="scratch|pretrained|adapted|fusion",


SYNTHETIC_SCENES = one_of(SYNTHETIC.index)  # wildcard constraint of the rules for synthetic scenes only
SYNTHETIC_DJI_SCENES = one_of(SYNTHETIC_DJI.index)
DJI_SCENES = one_of(DJI.index)


def survey_dir(wildcards):
    return SCENES.loc[wildcards.scene, "survey"]


def survey_folder_of(scene):
    """The survey folder as an input of the jobs that read its images. A real folder is ancient(): its labels/
    live inside it, and a label edit must not rerun reconstruction (the folder's tables are tracked by ingest)."""
    root = SCENES.loc[scene, "survey"]
    return root if scene in SYNTHETIC.index or scene in DJI.index else ancient(root)


def survey_folder(wildcards):
    """Input function: survey_folder_of the job's scene."""
    return survey_folder_of(wildcards.scene)


def synth_settings_of(scene):
    """The generator's settings for one scene: config defaults, per-scene overrides, sheet seed."""
    settings = {k: v for k, v in config.get("synthetic", {}).items() if k != "scenes"}
    settings.update(config.get("synthetic", {}).get("scenes", {}).get(scene, {}))
    row = SCENES.loc[scene]
    settings.update(seed=int(row.seed or 0), thermal=row.synthetic == "rgbt")
    return settings


@functools.cache
def planned_scene(scene):
    """A synthetic scene's frames from its flight plan, for the memory models of a plan made before anything
    exists (segfly.project.resources.PlannedScene); a real scene's are its manifest's."""
    return PlannedScene.synthetic(synth_settings_of(scene)) if scene in SYNTHETIC.index else PlannedScene()


def all_targets():
    """Everything `all` builds, known when the workflow is read (a real scene's products whose layout needs its
    manifest come through results/<scene>/summary.md)."""
    targets = ["results/frames.parquet", "results/frames_summary.md"]
    targets += expand("results/{scene}/previews", scene=SCENES.index)
    targets += expand("results/{scene}/synth_check", scene=SYNTHETIC.index)
    targets += ["results/evaluation/confidence_calibration.parquet"] if len(SYNTHETIC) else []
    return targets + core_targets() + export_targets() + firefly_targets() + selfcheck_targets()


# ---- reconstruction and the geometry the core uses
GEOMETRY = config["geometry"]["source"]
RECON_MODALITIES = config["reconstruction"]["modalities"]


def mvs_settings(modality):
    """reconstruction.mvs for one modality (segfly.recon.mvs_settings.modality_settings)."""
    return modality_settings(config["reconstruction"]["mvs"], modality)


GEOMETRY_FILES = {
    "points": "points.ply",
    "visibility": "visibility.npz",
    "poses": "poses.parquet",
    "cameras": "cameras.yaml",
}


def imported(key, default=None):
    """Input/param function: ``key`` of the job's scene's reconstruction.import entry (``default`` when left out;
    a required key without one)."""

    def of_scene(wildcards):
        entry = config["reconstruction"]["import"][wildcards.scene]
        return entry[key] if default is None else entry.get(key, default)

    return of_scene


def geometry(name):
    """Input function: the geometry stage's ``name`` (points, visibility, poses, cameras) of a scene: its base
    reconstruction's (segfly.project.plan: the RGB one, a thermal-only flight's thermal one)."""

    def path(wildcards):
        folder = {
            "oracle": f"results/{wildcards.scene}/oracle",
            "import": f"results/{wildcards.scene}/reconstruction/rgb/import",
        }.get(GEOMETRY)
        if folder is None:  # reconstruction: the cloud from the dense stage, poses and cameras from SfM
            stage = "dense" if name in ("points", "visibility") else "sparse"
            folder = f"results/{wildcards.scene}/reconstruction/{scene_plan(wildcards.scene).base}/{stage}"
        return f"{folder}/{GEOMETRY_FILES[name]}"

    return path


def geometry_correspondences(wildcards):
    """Whether a scene's visibility.npz records the views that produced each point (the dense stage, an import
    densified by our MVS) rather than a z-buffer test (an imported cloud) or true depth (oracle): lift.visibility
    auto votes through it then."""
    if GEOMETRY == "import":
        return "cloud" not in config["reconstruction"]["import"][wildcards.scene]
    return GEOMETRY == "reconstruction"


def reconstruction_gate(modality):
    """Input function: the quality gate a scene's {modality} reconstruction must pass before labels are made
    from it (the reconstruction_gate rule); ``base``: the reconstruction holding its semantic cloud (segfly.project.plan);
    none when that geometry is not our reconstruction."""

    def path(wildcards):
        which = scene_plan(wildcards.scene).base if modality == "base" else modality
        if which not in scene_plan(wildcards.scene).reconstructed:
            return []
        return f"results/{wildcards.scene}/reconstruction/{which}/gate.yaml"

    return path


def reconstruction_targets():
    if GEOMETRY != "reconstruction":
        return []
    # Real scenes: their reconstructions gated (what their manifest says they were flown with), and the RGB
    # one's comparison where a reference cloud is configured.
    real = [s for s in SCENES.index if s not in SYNTHETIC.index]
    targets = expand("results/{scene}/reconstruction/gates.md", scene=real)
    targets += expand(
        "results/{scene}/reconstruction/rgb/reference.md",
        scene=[s for s in real if s in config["reconstruction"]["reference"]],
    )
    for scene in SYNTHETIC.index:
        modalities, _ = scene_layout(scene)
        targets += expand(
            "results/{scene}/reconstruction/{modality}/evaluation.md",
            scene=scene,
            modality=[m for m in modalities if m in RECON_MODALITIES],
        )
    return targets


def scene_plan(scene):
    """What the scene builds (segfly.project.plan): its base reconstruction, label source and registration."""
    modalities, _ = scene_layout(scene)
    return plan_scene(
        modalities,
        RECON_MODALITIES,
        config["registration"]["enabled"],
        classified=scene in CLASSIFIED,
        cloud_labelled=scene in CLOUD_LABELLED,
        geometry=GEOMETRY,
    )


# ---- RGB-thermal registration
def registers(scene):
    """A scene's thermal frames are registered to its RGB cloud where it has both and both are reconstructed."""
    return scene_plan(scene).registered


def view_geometry(name):
    """Input function: the poses or cameras a {modality} render uses; thermal ones registered."""

    def path(wildcards):
        if wildcards.modality == "thermal" and registers(wildcards.scene):
            return f"results/{wildcards.scene}/registration/{GEOMETRY_FILES[name]}"
        return geometry(name)(wildcards)

    return path


def registration_evaluations():
    """Synthetic RGB-T scenes' registration measured against their truth (known before they are built)."""
    return [f"results/{scene}/registration/evaluation" for scene in filter(registers, SYNTHETIC.index)]


def rgb_aligned_targets(scene):
    if not registers(scene):
        return []
    return expand("results/{scene}/registration/rgb_aligned/{alt}m", scene=scene, alt=scene_layout(scene)[1])


def feature_check_targets(scene):
    return [f"results/{scene}/registration/features"] if registers(scene) else []


def feature_checks(wildcards):
    """Input function: every registered scene's feature check (a real scene's known once its manifest is)."""
    return [t for scene in SCENES.index for t in feature_check_targets(scene)]


def registration_targets():
    """Synthetic scenes' (a real scene's come with its summary, see scene_products), and the feature checks of
    every scene gathered where one may register."""
    targets = [t for scene in SYNTHETIC.index for t in rgb_aligned_targets(scene) + feature_check_targets(scene)]
    may_register = len(REAL) or any(map(registers, SYNTHETIC.index))
    gathered = (
        ["results/evaluation/registration_features.md"] if config["registration"]["enabled"] and may_register else []
    )
    return targets + registration_evaluations() + gathered


# ---- the 2D-3D-2D core
# The lifting's settings (segfly.labels.lift.LiftSettings) apart from its class prior, which names classes.
LIFT_SETTINGS = {k: v for k, v in config["lift"].items() if k != "class_prior"}
# Every scene goes the whole way. Synthetic scenes have held-out truth (evaluate_scene); real scenes have
# manual labels (workflow/rules/labelling.smk) and are scored on the labelled frames beyond the list.
CORE = SCENES
REAL = SCENES[~SCENES.index.isin(SYNTHETIC.index)]
REAL_SCENES = one_of(REAL.index)  # wildcard constraint of their rules


def scene_layout(scene):
    """(modalities, altitudes) of a scene: a synthetic scene's from its settings, a real scene's from its
    manifest (ingest is a checkpoint)."""
    if scene in SYNTHETIC.index:
        return synthetic_layout(synth_settings_of(scene))
    return manifest_layout(
        pd.read_parquet(checkpoints.ingest.get(scene=scene).output[0], columns=["modality", "altitude_m"])
    )


# Classified point clouds as a label source (workflow/rules/classified.smk, segfly.labels.classified).
SEMANTIC = config["semantic"]
CLASSIFIED = [s for s in SEMANTIC["clouds"] if s in SCENES.index]  # scenes with a classified cloud
# Another scene's semantic cloud as a classified cloud: its labels are taxonomy ids already.
TAXONOMY_CODES = {c.id: c.name for c in Taxonomy.load(config["taxonomy"]).classes}
CLOUD_LABELLED = CLASSIFIED if SEMANTIC["source"] == "cloud" else []  # their semantic cloud: the classified one
CLOUD_MANUAL = [s for s in CLASSIFIED if SEMANTIC["clouds"][s].get("manual_labels")]  # its renders: manual labels


def _check_classified():
    problems = [
        f"semantic.clouds.{s}: manual_labels is for lifting, but semantic.source is cloud (no lifting)"
        for s in CLOUD_MANUAL
        if s in CLOUD_LABELLED
    ]
    problems += [
        f"semantic.clouds.{s}: manual_labels needs a real scene (a synthetic one's come from its truth)"
        for s in CLOUD_MANUAL
        if s in SYNTHETIC.index
    ]
    problems += [
        f"semantic.clouds.{s}: no scene {s} in {config['scenes']}" for s in SEMANTIC["clouds"] if s not in SCENES.index
    ]
    for s, entry in SEMANTIC["clouds"].items():  # another scene's cloud: a scene of the sheet, not one it labels
        other = entry.get("scene")
        if other and (other not in SCENES.index or other == s or SEMANTIC["clouds"].get(other, {}).get("scene")):
            problems.append(
                f"semantic.clouds.{s}.scene: {other} is no other scene of {config['scenes']} that makes its own "
                "semantic cloud"
            )
    if problems:
        raise WorkflowError("; ".join(problems))


_check_classified()


def classified_source(scene):
    """The fields of segfly.labels.classified.CloudSource for a scene's cloud (semantic.classes unless it has its own);
    another scene's cloud (``scene``) is its semantic cloud, labelled in taxonomy ids."""
    entry = {k: v for k, v in SEMANTIC["clouds"][scene].items() if k != "manual_labels"}
    if entry.get("scene"):
        return {"path": semantic_cloud_of(entry["scene"]), "classes": TAXONOMY_CODES, "crs": None, **entry}
    return {"classes": SEMANTIC["classes"], **entry}


def semantic_cloud_of(scene):
    """The labelled cloud rendering, evaluation and export read (one place to switch its source): lifting's,
    or the scene's classified cloud with semantic.source: cloud and for a scene without RGB frames
    (workflow/rules/classified.smk)."""
    if scene_plan(scene).labels == "cloud":
        return f"results/{scene}/classified/semantic.ply"
    return f"results/{scene}/semantic/semantic.ply"


def semantic_cloud(wildcards):
    """Input function: semantic_cloud_of the job's scene."""
    return semantic_cloud_of(wildcards.scene)


def rendered_of(scene):
    """A scene's rendered label folders, one per modality and altitude."""
    modalities, altitudes = scene_layout(scene)
    return expand("results/{scene}/labels/{modality}/{alt}m", scene=scene, modality=modalities, alt=altitudes)


def rendered_targets(wildcards):
    """Input function: rendered_of the job's scene."""
    return rendered_of(wildcards.scene)


def synthetic_dji_truth(scene):
    """The truth synth_dji writes beside a synthetic DJI folder, labels/ and depth/ of every frame."""
    return f"{SYNTHETIC_DJI_ROOT}/{scene}_truth"


def given_labels_dir(scene):
    """Where a person puts a scene's manual labels: a survey folder's labels/; a DJI scene's (whose survey is
    generated) and a synthetic scene's (the truth stands in for the annotator) resources/annotations/<scene>/;
    with semantic.clouds.<scene>.manual_labels, the renders of its classified cloud (classified.smk); a
    synthetic DJI folder's truth labels, every frame's (those off the annotation list are held out and scored)."""
    if scene in CLOUD_MANUAL:
        return f"results/{scene}/classified/labels"
    if scene in SYNTHETIC_DJI.index:
        return f"{synthetic_dji_truth(scene)}/labels"
    if scene in SYNTHETIC.index or scene in DJI.index:
        return f"resources/annotations/{scene}"
    return f"{SCENES.loc[scene, 'survey']}/labels"


def manual_labels(wildcards):
    """The manual labels lifting and export read: a synthetic scene's per listed frame (checkpointed list);
    a real scene's accepted folder (results/<scene>/manual/: checked, converted to ids)."""
    if wildcards.scene not in SYNTHETIC.index:
        return f"results/{wildcards.scene}/manual"
    listing = checkpoints.select_sources.get(scene=wildcards.scene).output.listing
    frame_ids = pd.read_parquet(listing).frame_id
    return [f"resources/annotations/{wildcards.scene}/{f}.png" for f in frame_ids]


def labels_dir(wildcards):
    if wildcards.scene in SYNTHETIC.index:
        return f"resources/annotations/{wildcards.scene}"
    return f"results/{wildcards.scene}/manual"


def given_labels(wildcards):
    """A real scene's label files as they are now: adding, removing or editing one reruns accept_labels."""
    if wildcards.scene in CLOUD_MANUAL:  # made by a rule, not by a person
        return given_labels_dir(wildcards.scene)
    if wildcards.scene in SYNTHETIC_DJI.index:  # the truth folder, written with the DJI folder
        return synthetic_dji_truth(wildcards.scene)
    return [str(p) for p in label_files(given_labels_dir(wildcards.scene))]  # a JPEG too: accept_labels names it


def evaluation_targets():
    """Against truth: a synthetic scene's full evaluation; a real scene's held-out manual labels."""
    return (
        expand("results/{scene}/evaluation", scene=SYNTHETIC.index)
        + expand("results/{scene}/held_out", scene=REAL.index)
        + (["results/evaluation/held_out.parquet"] if len(REAL) else [])
        + (["results/evaluation/transfer.md"] if len(SYNTHETIC) else [])
    )


def scene_products(wildcards):
    """A real scene's layout-dependent products (its manifest is a checkpoint): labels, RGB_aligned and export
    per modality and altitude, the held-out scores; gathered by scene_summary, so only that job waits for it."""
    scene = wildcards.scene
    return {
        "rendered": rendered_targets(wildcards),
        "aligned": rgb_aligned_targets(scene),
        "feature_checks": feature_check_targets(scene),
        "exports": export_dirs([scene]),
        "held_out": f"results/{scene}/held_out",
    }


def core_targets():
    """Synthetic scenes' products by name (their layout is known); a real scene's through its summary."""
    targets = [t for scene in SYNTHETIC.index for t in rendered_of(scene)]
    targets += expand("results/{scene}/sources/to_label", scene=REAL.index)
    targets += expand("results/{scene}/summary.md", scene=REAL.index)
    return targets + evaluation_targets() + reconstruction_targets() + registration_targets()
