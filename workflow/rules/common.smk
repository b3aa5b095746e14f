# Configuration, the scene sheet, and the input functions every rule file uses.
import glob
import os
import re
from pathlib import Path

import pandas as pd
from snakemake.utils import validate

validate(config, "../schemas/config.schema.yaml")

# Each workflow script puts this checkout's src/ first on sys.path, so jobs run the package
# version of the workflow that launched them (in .venv, under --sdm conda, on cluster nodes).
CONDA_ENV = "../../envs/segfly.yaml"

SYNTHETIC_ROOT = "resources/surveys"


def _load_scene_sheet(path):
    sheet = pd.read_csv(path, sep="\t", dtype=str, comment="#", keep_default_na=False)
    validate(sheet, "../schemas/scenes.schema.yaml")
    if "dji" not in sheet:
        sheet["dji"] = ""
    problems = []
    if sheet.scene.duplicated().any():
        problems.append(f"duplicated scene names: {sorted(set(sheet.scene[sheet.scene.duplicated()]))}")
    for row in sheet.itertuples():
        sources = [name for name in ("survey", "synthetic", "dji") if getattr(row, name)]
        if not sources:
            problems.append(f"scene {row.scene}: give a survey folder, a dji image folder, or synthetic: rgb|rgbt")
        if len(sources) > 1:
            problems.append(f"scene {row.scene}: give one of survey, dji, synthetic (got {sources}); synthetic and "
                            f"dji scenes are written into {SYNTHETIC_ROOT}/{row.scene}")
    if problems:
        raise ValueError(f"{path}: " + "; ".join(problems))
    sheet["survey"] = [r.survey or f"{SYNTHETIC_ROOT}/{r.scene}" for r in sheet.itertuples()]
    return sheet.set_index("scene", drop=False)


SCENES = _load_scene_sheet(config["scenes"])
SYNTHETIC = SCENES[SCENES.synthetic != ""]
DJI = SCENES[SCENES.dji != ""]


wildcard_constraints:
    scene="|".join(map(re.escape, SCENES.index)),


def survey_dir(wildcards):
    return SCENES.loc[wildcards.scene, "survey"]


def survey_inputs(wildcards):
    """A generated (synthetic, DJI) survey is one directory target; a real one is tracked by its tables and labels."""
    root = survey_dir(wildcards)
    if wildcards.scene in SYNTHETIC.index or wildcards.scene in DJI.index:
        return {"survey": root}
    labels = sorted(glob.glob(f"{root}/labels/*.png"))
    return {"tables": [f"{root}/{name}" for name in ("survey.yaml", "cameras.yaml", "poses.csv")], "labels": labels}


def synth_settings(wildcards):
    """The generator's settings for one scene: config defaults, per-scene overrides, sheet seed."""
    settings = {k: v for k, v in config.get("synthetic", {}).items() if k != "scenes"}
    settings.update(config.get("synthetic", {}).get("scenes", {}).get(wildcards.scene, {}))
    row = SCENES.loc[wildcards.scene]
    settings.update(seed=int(row.seed or 0), thermal=row.synthetic == "rgbt")
    return settings


def synth_mem_mb(wildcards, threads):
    """Per rendering process: world, sun map and buffers of about 150 bytes per pixel of the larger camera."""
    s = synth_settings(wildcards)
    cameras = [s.get("rgb_camera", {"width": 1000, "height": 750})]
    if s["thermal"]:
        cameras.append(s.get("thermal_camera", {"width": 640, "height": 512}))
    pixels = max(c["width"] * c["height"] for c in cameras)
    return int(1500 + threads * (1000 + 150 * pixels / 1e6))


def synth_frame_estimate(wildcards):
    """Frames a synthetic scene will have (for resources); flights scale with area / altitude^2."""
    s = synth_settings(wildcards)
    size = s.get("size_m", 150.0)
    per_altitude = sum((size / (0.09 * a) + 1) ** 2 for a in s.get("altitudes_m", [30, 40, 50]))
    return int(per_altitude * (2 if s["thermal"] else 1))


def all_targets():
    targets = ["results/frames.parquet", "results/frames_summary.md"]
    targets += expand("results/{scene}/previews", scene=SCENES.index)
    targets += expand("results/{scene}/synth_check", scene=SYNTHETIC.index)
    return targets + core_targets() + export_targets() + firefly_targets()


# ---- reconstruction and the geometry the core uses
GEOMETRY = config["geometry"]["source"]
RECON_MODALITIES = config["reconstruction"]["modalities"]


def _manifest(frames_path, columns):
    """A scene's manifest columns; empty while the manifest is still to be built (a dry run plans jobs
    before it exists; resources are evaluated again when the job starts)."""
    if not os.path.exists(frames_path):
        return pd.DataFrame({c: pd.Series(dtype="int64" if c != "modality" else "object") for c in columns})
    return pd.read_parquet(frames_path, columns=columns)


def modality_frames(frames_path, modality):
    """Frames of one modality in a scene's manifest (sizes resources once the manifest exists)."""
    frames = _manifest(frames_path, ["modality"])
    return int((frames.modality == modality).sum())


def mvs_mem_mb(frames_path, modality, threads):
    """Per thread two frames and their maps (~60 B a pixel), plus fusion's consistent samples: every
    fusion_stride-th pixel, ~75 B each while voxelised (376 frames of 0.75 Mpx peaked at 7.0 GB)."""
    frames = _manifest(frames_path, ["modality", "width", "height"])
    pixels = (frames.width * frames.height)[frames.modality == modality]
    stride = config["reconstruction"]["mvs"].get("fusion_stride", 2)
    per_thread = 60 * (pixels.max() if len(pixels) else 0) / 1e6
    return int(2000 + threads * per_thread + 75 * pixels.sum() / stride ** 2 / 1e6)


GEOMETRY_FILES = {"points": "points.ply", "visibility": "visibility.npz", "poses": "poses.parquet",
                  "cameras": "cameras.yaml"}


def geometry(name):
    """Input function: the geometry stage's ``name`` (points, visibility, poses, cameras) of a scene."""
    def path(wildcards):
        folder = {"oracle": f"results/{wildcards.scene}/oracle",
                  "import": f"results/{wildcards.scene}/reconstruction/rgb/import"}.get(GEOMETRY)
        if folder is None:  # reconstruction: the cloud from the dense stage, poses and cameras from SfM
            stage = "dense" if name in ("points", "visibility") else "sparse"
            folder = f"results/{wildcards.scene}/reconstruction/rgb/{stage}"
        return f"{folder}/{GEOMETRY_FILES[name]}"
    return path


def oracle_comparison(wildcards):
    """With geometry.compare_oracle, the oracle geometry a synthetic scene is also scored with."""
    if GEOMETRY == "oracle" or not config["geometry"]["compare_oracle"] or wildcards.scene not in SYNTHETIC.index:
        return {}
    s = wildcards.scene
    return {"oracle_points": f"results/{s}/oracle/points.ply", "oracle_poses": f"results/{s}/oracle/poses.parquet"}


def reconstruction_targets():
    if GEOMETRY != "reconstruction":
        return []
    # Real scenes: the RGB reconstruction, and its comparison where a reference cloud is configured.
    real = [s for s in SCENES.index if s not in SYNTHETIC.index]
    targets = expand("results/{scene}/reconstruction/rgb/dense/points.ply", scene=real)
    targets += expand("results/{scene}/reconstruction/rgb/reference.md", scene=[
        s for s in real if s in config["reconstruction"]["reference"]])
    for scene in SYNTHETIC.index:
        modalities, _ = scene_layout(scene)
        targets += expand("results/{scene}/reconstruction/{modality}/evaluation.md", scene=scene,
                          modality=[m for m in modalities if m in RECON_MODALITIES])
    return targets


# ---- RGB-thermal registration
def registers(scene):
    """A thermal scene is registered when its thermal frames are reconstructed."""
    return (config["registration"]["enabled"] and "thermal" in RECON_MODALITIES
            and "thermal" in scene_layout(scene)[0])


def view_geometry(name):
    """Input function: the poses or cameras a {modality} render uses; thermal ones registered."""
    def path(wildcards):
        if wildcards.modality == "thermal" and registers(wildcards.scene):
            return f"results/{wildcards.scene}/registration/{GEOMETRY_FILES[name]}"
        return geometry(name)(wildcards)
    return path


def registration_targets():
    targets = []
    for scene in filter(registers, CORE.index):
        targets += expand("results/{scene}/registration/rgb_aligned/{alt}m", scene=scene, alt=scene_layout(scene)[1])
        targets += [f"results/{scene}/registration/evaluation"] if scene in SYNTHETIC.index else []
    return targets


# ---- the 2D-3D-2D core
# Scenes the core builds: the synthetic ones, whose frame layout is known before they are generated
# (a real scene's layout comes from its manifest; see scene_layout).
CORE = SYNTHETIC


def scene_layout(scene):
    """(modalities, altitudes) of a scene, known before it is built."""
    s = synth_settings(type("W", (), {"scene": scene}))
    modalities = ["rgb", "thermal"] if s["thermal"] else ["rgb"]
    return modalities, [int(a) for a in s.get("altitudes_m", [30, 40, 50])]


def rendered_targets(wildcards):
    modalities, altitudes = scene_layout(wildcards.scene)
    return expand("results/{scene}/labels/{modality}/{alt}m", scene=wildcards.scene, modality=modalities, alt=altitudes)


def manual_labels(wildcards):
    """Label files of the frames on the (checkpointed) annotation list."""
    listing = checkpoints.select_sources.get(scene=wildcards.scene).output.listing
    frame_ids = pd.read_parquet(listing).frame_id
    if wildcards.scene in SYNTHETIC.index:
        return [f"resources/annotations/{wildcards.scene}/{f}.png" for f in frame_ids]
    return [f"{survey_dir(wildcards)}/labels/{f}.png" for f in frame_ids]


def labels_dir(wildcards):
    if wildcards.scene in SYNTHETIC.index:
        return f"resources/annotations/{wildcards.scene}"
    return f"{survey_dir(wildcards)}/labels"


def core_targets():
    targets = [t for scene in CORE.index for t in rendered_targets(type("W", (), {"scene": scene}))]
    targets += expand("results/{scene}/evaluation", scene=CORE.index)
    targets += ["results/evaluation/transfer.md"] if len(CORE) else []
    return targets + reconstruction_targets() + registration_targets()


# ---- the dataset export
EXPORT_DIRS = {"RGB": "rgb", "thermal": "thermal"}


def export_inputs(wildcards):
    """Rendered labels (and, for registered thermal scenes, RGB_aligned) of one scene and modality."""
    modality = EXPORT_DIRS[wildcards.mdir]
    _, altitudes = scene_layout(wildcards.scene)
    inputs = {"rendered": expand("results/{scene}/labels/{modality}/{alt}m", scene=wildcards.scene,
                                 modality=modality, alt=altitudes)}
    if modality == "thermal" and registers(wildcards.scene):
        inputs["aligned"] = expand("results/{scene}/registration/rgb_aligned/{alt}m", scene=wildcards.scene,
                                   alt=altitudes)
    return inputs


def export_dirs():
    """results/dataset/<RGB|thermal>/<scene> of every core scene and modality it has."""
    return [f"results/dataset/{mdir}/{scene}" for scene in CORE.index for mdir, modality in EXPORT_DIRS.items()
            if modality in scene_layout(scene)[0]]


def export_targets():
    clouds = expand("results/dataset/pointclouds/{scene}.ply", scene=CORE.index)
    return export_dirs() + clouds + (["results/dataset/statistics"] if len(CORE) else [])


# ---- Firefly (the segmentation baseline, workflow/rules/firefly.smk)
FIREFLY_ENV = "../../envs/firefly.yaml"
FIREFLY_DATASET = {"statistics": "results/dataset/statistics", "metadata": expand("results/dataset/{mdir}/metadata.csv",
                   mdir=sorted({Path(d).parent.name for d in export_dirs()}))}
# A GPU for full runs (the SLURM profile names the partition); smoke runs are CPU-only.
FIREFLY_RESOURCES = {"gpu": lambda wc: 0 if wc.run == "smoke" else 1,
                     "mem_mb": lambda wc: 4000 if wc.run == "smoke" else 64000,
                     "runtime": lambda wc: 30 if wc.run == "smoke" else 1440}


def firefly_settings(wildcards):
    """The firefly section as the stage reads it, with the smoke overrides for run=smoke."""
    return {"section": config["firefly"], "run": wildcards.run}


def firefly_thermal_start(wildcards):
    """Stage (iii) starts from stage (ii) (adapted, fusion) or from the RGB model (scratch, pretrained)."""
    if wildcards.regime in ("adapted", "fusion"):
        return f"results/firefly/{wildcards.run}/adapt"
    return f"results/firefly/{wildcards.run}/rgb_pseudo"


def firefly_thermal_models(wildcards):
    regimes = list(config["firefly"]["thermal_regimes"]) + (["fusion"] if config["firefly"]["fusion"] else [])
    return expand("results/firefly/{run}/thermal_{regime}", run=wildcards.run, regime=regimes)


def firefly_targets():
    return ["results/firefly/full/evaluation"] if config["firefly"]["enabled"] else []
