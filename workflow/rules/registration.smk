# RGB-thermal registration through 3D (paper 3.4): the thermal cloud aligned to the RGB cloud, the
# registered thermal poses (thermal labels are rendered with them, see view_geometry), RGB_aligned
# images per altitude, and on synthetic scenes the registration measured against the truth.
# A scene whose thermal cloud does not align fails register_thermal with the reason; its RGB targets do
# not depend on it (snakemake -k builds them all).


rule register_thermal:
    input:
        frames="results/{scene}/frames.parquet",
        thermal_gate=reconstruction_gate("thermal"),
        thermal_points="results/{scene}/reconstruction/thermal/dense/points.ply",
        thermal_model="results/{scene}/reconstruction/thermal/sparse/model",
        thermal_poses="results/{scene}/reconstruction/thermal/sparse/poses.parquet",
        thermal_cameras="results/{scene}/reconstruction/thermal/sparse/cameras.yaml",
        rgb_points=geometry("points"),
        rgb_cameras=geometry("cameras"),
    output:
        transform="results/{scene}/registration/transform.yaml",
        poses="results/{scene}/registration/poses.parquet",
        cameras="results/{scene}/registration/cameras.yaml",
        report="results/{scene}/registration/report.md",
        report_table="results/{scene}/registration/report.parquet",
    log:
        "logs/register/{scene}.log",
    benchmark:
        "benchmarks/register/{scene}.tsv"
    conda:
        CONDA_ENV
    threads: job_threads(2)
    resources:
        mem_mb=8000,
        runtime=30,
    params:
        settings=config["registration"]["icp"],
    script:
        "../scripts/register_thermal.py"


rule rgb_aligned:
    """Each thermal frame's RGB twin resampled into the thermal image plane (registration.warp)."""
    input:
        frames="results/{scene}/frames.parquet",
        points=geometry("points"),
        rgb_poses=geometry("poses"),
        thermal_poses="results/{scene}/registration/poses.parquet",
        cameras="results/{scene}/registration/cameras.yaml",
        survey=survey_folder,
    output:
        directory("results/{scene}/registration/rgb_aligned/{alt}m"),
    log:
        "logs/rgb_aligned/{scene}/{alt}m.log",
    benchmark:
        "benchmarks/rgb_aligned/{scene}/{alt}m.tsv"
    conda:
        CONDA_ENV
    threads: job_threads(2)  # frames aligned in parallel (segfly.base.parallel): one RGB frame and its maps per worker
    resources:
        mem_mb=lambda wc, threads: 3000 + 1000 * threads,
        runtime=30,
    params:
        warp=config["registration"]["warp"],
    script:
        "../scripts/rgb_aligned.py"


rule registration_features:
    """The registration measured without truth, real scenes too (segfly.register.feature_check): checkpoints
    matched between each RGB_aligned image and its thermal frame, within 1, 3 and 5 px."""
    input:
        frames="results/{scene}/frames.parquet",
        aligned=lambda wc: rgb_aligned_targets(wc.scene),
    output:
        report(
            directory("results/{scene}/registration/features"),
            patterns=["checks/{name}.png"],
            caption="../report/registration_features.rst",
            category="Registration",
            subcategory="{scene}",
        ),
    log:
        "logs/registration_features/{scene}.log",
    benchmark:
        "benchmarks/registration_features/{scene}.tsv"
    conda:
        CONDA_ENV
    resources:
        mem_mb=2000,
        runtime=30,
    params:
        settings=config["registration"]["feature_check"],
        check_frames=config["registration"]["check_frames"],
    script:
        "../scripts/registration_features.py"


rule registration_summary:
    """Every registered scene's feature check in one table (results/evaluation/registration_features)."""
    input:
        feature_checks,
    output:
        "results/evaluation/registration_features.parquet",
        "results/evaluation/registration_features.md",
    log:
        "logs/registration_summary.log",
    conda:
        CONDA_ENV
    script:
        "../scripts/registration_summary.py"


rule evaluate_registration:
    """Thermal pose errors and warped RGB truth vs thermal truth for every warp, with check images."""
    input:
        frames="results/{scene}/frames.parquet",
        points=geometry("points"),
        rgb_poses=geometry("poses"),
        sfm_poses="results/{scene}/reconstruction/thermal/sparse/poses.parquet",
        thermal_poses="results/{scene}/registration/poses.parquet",
        cameras="results/{scene}/registration/cameras.yaml",
        survey=survey_folder,
    output:
        report(
            directory("results/{scene}/registration/evaluation"),
            patterns=["checks/{name}.png"],
            caption="../report/registration.rst",
            category="Registration",
            subcategory="{scene}",
        ),
    log:
        "logs/evaluate_registration/{scene}.log",
    benchmark:
        "benchmarks/evaluate_registration/{scene}.tsv"
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    conda:
        CONDA_ENV
    resources:
        mem_mb=4000,
        runtime=30,
    params:
        frames_per_altitude=config["registration"]["evaluation_frames"],
        check_frames=config["registration"]["check_frames"],
        taxonomy=config["taxonomy"],
    script:
        "../scripts/evaluate_registration.py"


# ---- the warp default by measurement (segfly.evaluate.warp_sweep): both warps over small synthetic scenes with
# other thermal lenses and tilts than the demo's; its own target (`snakemake -j2 warp_sweep`, ~5 CPU-minutes).
from segfly.evaluate.sweep_cases import SweepSettings

WARP_SWEEP_CASES = SweepSettings.from_dict(config["registration"]["warp_sweep"]).cases()


rule warp_sweep_case:
    """One lens and tilt: a small synthetic RGB-T survey generated in a temporary folder, both warps scored."""
    output:
        "results/evaluation/warp_sweep/{case}.parquet",
    log:
        "logs/warp_sweep/{case}.log",
    benchmark:
        "benchmarks/warp_sweep/{case}.tsv"
    wildcard_constraints:
        case="|".join(map(re.escape, WARP_SWEEP_CASES)),
    conda:
        CONDA_ENV
    resources:
        mem_mb=3000,
        runtime=20,
    params:
        case=lambda wc: WARP_SWEEP_CASES[wc.case],
        settings=config["registration"]["warp_sweep"],
        synthetic=config["synthetic"],
        taxonomy=config["taxonomy"],
    script:
        "../scripts/warp_sweep_case.py"


rule warp_sweep:
    """The cases in one table, each warp's mean and worst accuracy, and the warp the measurement prefers."""
    input:
        expand("results/evaluation/warp_sweep/{case}.parquet", case=WARP_SWEEP_CASES),
    output:
        table="results/evaluation/warp_sweep.parquet",
        markdown="results/evaluation/warp_sweep.md",
    log:
        "logs/warp_sweep.log",
    conda:
        CONDA_ENV
    script:
        "../scripts/warp_sweep.py"
