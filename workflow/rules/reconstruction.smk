# Reconstruction: SfM with the recorded poses as priors, then dense MVS, per scene and modality.
# Scratch (the feature database, cached depth maps) lives under work/, which no rule declares, so an
# interrupted dense run resumes from the depth maps it already has; labels are no input here, so a
# label edit never reruns reconstruction.


include: "helpers/reconstruction.smk"


rule sfm:
    """Sparse model, refined poses and refined calibration of one modality of a scene."""
    input:
        frames="results/{scene}/frames.parquet",
        survey=survey_folder,
    output:
        model=directory("results/{scene}/reconstruction/{modality}/sparse/model"),
        poses="results/{scene}/reconstruction/{modality}/sparse/poses.parquet",
        cameras="results/{scene}/reconstruction/{modality}/sparse/cameras.yaml",
        report="results/{scene}/reconstruction/{modality}/sparse/report.md",
        report_table="results/{scene}/reconstruction/{modality}/sparse/report.parquet",
        summary="results/{scene}/reconstruction/{modality}/sparse/summary.yaml",
    log:
        "logs/sfm/{scene}/{modality}.log",
    benchmark:
        "benchmarks/sfm/{scene}/{modality}.tsv"
    conda:
        CONDA_ENV
    threads: job_threads(8)
    resources:
        mem_mb=lambda wc, input: 1500 + 6 * modality_frames(input.frames, wc.modality, planned_scene(wc.scene)),
        runtime=lambda wc, input: 10 + modality_frames(input.frames, wc.modality, planned_scene(wc.scene)) // 20,
    params:
        settings=lookup(dpath="reconstruction/sfm/{modality}", within=config),
        gates=HEALING_GATES,
        work="results/{scene}/reconstruction/{modality}/work/sfm",
    script:
        "../scripts/sfm.py"


rule mvs:
    """Dense cloud (normals, per-point visibility) of one modality of a scene (reconstruction.dense)."""
    input:
        frames="results/{scene}/frames.parquet",
        model="results/{scene}/reconstruction/{modality}/sparse/model",
        cameras="results/{scene}/reconstruction/{modality}/sparse/cameras.yaml",
    output:
        points="results/{scene}/reconstruction/{modality}/dense/points.ply",
        visibility="results/{scene}/reconstruction/{modality}/dense/visibility.npz",
        report="results/{scene}/reconstruction/{modality}/dense/report.md",
        report_table="results/{scene}/reconstruction/{modality}/dense/report.parquet",
    log:
        "logs/mvs/{scene}/{modality}.log",
    benchmark:
        "benchmarks/mvs/{scene}/{modality}.tsv"
    conda:
        CONDA_ENV
    threads: job_threads(8)
    resources:
        mem_mb=lambda wc, input, threads: mvs_mem_mb(
            input.frames,
            input.cameras,
            wc.modality,
            MvsSettings(**mvs_settings(wc.modality)),
            HEALING_GATES is not None,
            threads,
            planned_scene(wc.scene),
        ),
        runtime=lambda wc, input: 10 + modality_frames(input.frames, wc.modality, planned_scene(wc.scene)) // 10,
    params:
        method=config["reconstruction"]["dense"],
        settings=lambda wc: mvs_settings(wc.modality),
        gates=HEALING_GATES,
        work="results/{scene}/reconstruction/{modality}/work",
    script:
        "../scripts/mvs.py"


rule import_reconstruction:
    """An existing reconstruction (reconstruction.import) in the geometry stage's form; a COLMAP model
    given without a cloud is densified by our CPU MVS."""
    input:
        frames="results/{scene}/frames.parquet",
        survey=survey_folder,
        cloud=imported("cloud", default=[]),
        poses=imported("poses"),
    output:
        points="results/{scene}/reconstruction/rgb/import/points.ply",
        visibility="results/{scene}/reconstruction/rgb/import/visibility.npz",
        poses="results/{scene}/reconstruction/rgb/import/poses.parquet",
        cameras="results/{scene}/reconstruction/rgb/import/cameras.yaml",
    log:
        "logs/import/{scene}.log",
    conda:
        CONDA_ENV
    threads: job_threads(8)
    resources:
        mem_mb=8000,
    params:
        voxel_m=imported("voxel_m", default=0.1),
        mvs=mvs_settings("rgb"),
        work="results/{scene}/reconstruction/rgb/import_work",
    script:
        "../scripts/import_reconstruction.py"


rule evaluate_reconstruction:
    """Cloud accuracy and completeness against the true surface, pose errors against the true poses."""
    input:
        frames="results/{scene}/frames.parquet",
        survey=survey_folder,
        points="results/{scene}/reconstruction/{modality}/dense/points.ply",
        poses="results/{scene}/reconstruction/{modality}/sparse/poses.parquet",
        cameras="results/{scene}/reconstruction/{modality}/sparse/cameras.yaml",
        oracle="results/{scene}/oracle/points.ply",
        sfm_benchmark="benchmarks/sfm/{scene}/{modality}.tsv",
        mvs_benchmark="benchmarks/mvs/{scene}/{modality}.tsv",
    output:
        "results/{scene}/reconstruction/{modality}/evaluation.md",
        "results/{scene}/reconstruction/{modality}/evaluation.parquet",
    log:
        "logs/evaluate_reconstruction/{scene}/{modality}.log",
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    conda:
        CONDA_ENV
    resources:
        mem_mb=6000,
    script:
        "../scripts/evaluate_reconstruction.py"


rule compare_reference:
    """Our RGB dense cloud against another tool's of the same flight (reconstruction.reference), and the
    refined camera centres against the recorded GNSS positions."""
    input:
        frames="results/{scene}/frames.parquet",
        points="results/{scene}/reconstruction/rgb/dense/points.ply",
        poses="results/{scene}/reconstruction/rgb/sparse/poses.parquet",
        reference=reference_cloud,
    output:
        "results/{scene}/reconstruction/rgb/reference.md",
        "results/{scene}/reconstruction/rgb/reference.parquet",
    log:
        "logs/compare_reference/{scene}.log",
    conda:
        CONDA_ENV
    resources:
        mem_mb=6000,
    script:
        "../scripts/compare_reference.py"


rule reconstruction_gate:
    """The quality gates of one modality's reconstruction (reconstruction.gates): gate.yaml is written
    only when it passes (or reconstruction.accept_poor lets it through, marked), so lifting and
    registration, which depend on it, stop a scene whose geometry is not trustworthy; -k builds the rest."""
    input:
        summary="results/{scene}/reconstruction/{modality}/sparse/summary.yaml",
        poses="results/{scene}/reconstruction/{modality}/sparse/poses.parquet",
        points="results/{scene}/reconstruction/{modality}/dense/points.ply",
        dense_report="results/{scene}/reconstruction/{modality}/dense/report.parquet",
    output:
        "results/{scene}/reconstruction/{modality}/gate.yaml",
    log:
        "logs/reconstruction_gate/{scene}/{modality}.log",
    conda:
        CONDA_ENV
    resources:
        mem_mb=2000,
    params:
        settings=config["reconstruction"]["gates"],
        accept_poor=config["reconstruction"]["accept_poor"],
        mvs=lambda wc: mvs_settings(wc.modality),
    script:
        "../scripts/reconstruction_gate.py"


rule reconstruction_gates:
    """A real scene's reconstructions, one per modality its manifest holds (segfly.project.plan), each past its gate:
    their figures in one table (gates.md); a scene whose gate fails stops here, named by the gate's log."""
    input:
        scene_gates,
    output:
        "results/{scene}/reconstruction/gates.md",
    log:
        "logs/reconstruction_gates/{scene}.log",
    wildcard_constraints:
        scene=REAL_SCENES,
    conda:
        CONDA_ENV
    script:
        "../scripts/reconstruction_gates.py"
