# Oracle geometry: the synthetic truth as a reconstruction (geometry.source: oracle) and the true class
# of each point of whichever cloud the lifting used.


rule geometry_oracle:
    """Point cloud, visibility and RGB poses from the synthetic truth (geometry.source: oracle, and the
    reference the reconstruction is measured against)."""
    input:
        survey=survey_folder,
        frames="results/{scene}/frames.parquet",
    output:
        points="results/{scene}/oracle/points.ply",
        visibility="results/{scene}/oracle/visibility.npz",
        poses="results/{scene}/oracle/poses.parquet",
        cameras="results/{scene}/oracle/cameras.yaml",
        truth_labels="results/{scene}/oracle/truth_labels.npy",
    log:
        "logs/geometry_oracle/{scene}.log",
    benchmark:
        "benchmarks/geometry_oracle/{scene}.tsv"
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    conda:
        CONDA_ENV
    resources:
        mem_mb=6000,
        runtime=20,
    params:
        **config["geometry"]["oracle"],
    script:
        "../scripts/geometry_oracle.py"


rule point_truth:
    """The true class of each point of the geometry's cloud (for scoring the lifting): its nearest
    oracle point's class within 2 oracle voxels, else 0."""
    input:
        points=geometry("points"),
        oracle="results/{scene}/oracle/points.ply",
        oracle_labels="results/{scene}/oracle/truth_labels.npy",
    output:
        "results/{scene}/semantic/truth_labels.npy",
    log:
        "logs/point_truth/{scene}.log",
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    conda:
        CONDA_ENV
    params:
        max_distance_m=2 * config["geometry"]["oracle"]["voxel_m"],
    script:
        "../scripts/point_truth.py"
