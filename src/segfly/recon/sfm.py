"""Structure from motion with known poses (pycolmap): features, prior-guided matching, triangulation
from the recorded poses, and bundle adjustment that refines poses and distortion under the pose priors.

Aerial surveys come geo-referenced: image pairs come from overlapping ground footprints (cost linear
in frames, not quadratic), and with RTK-grade poses every frame enters with its recorded pose, points
are triangulated from them, and bundle adjustment with position priors (COLMAP's pose-prior adjuster)
refines poses, points and the lens distortion while the priors hold the block in the survey's world
frame. Triangulate -> adjust is repeated, as COLMAP's point_triangulator does. Poses metres and
degrees off (consumer GNSS) cannot be triangulated from: COLMAP's incremental mapping, fitted to the
recorded positions, starts those rounds instead (``start``: :func:`choose_start` picks it from the
survey's stated pose accuracy, and recorded poses that still fit poorly by the last round switch to
it). Frames left with too few 3D observations are reported by name and dropped.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pycolmap
from scipy.spatial import cKDTree

from segfly.base.camera import Camera, Pose, Similarity
from segfly.base.io import markdown_table, write_parquet, write_text, write_yaml
from segfly.inputs.manifest import pose_table
from segfly.inputs.survey import pose_of, write_cameras
from segfly.recon import features
from segfly.recon.gates import GateSettings, failures
from segfly.recon.healing import better, sparse_remedy

log = logging.getLogger(__name__)
pycolmap.logging.minloglevel = pycolmap.logging.WARNING  # COLMAP's per-image INFO lines drown the job logs


@dataclass(frozen=True)
class SfmSettings:
    max_features: int | None = None  # SIFT keypoints per image; None: by the image's size (features_for)
    peak_threshold: float = 0.0067  # SIFT contrast threshold (COLMAP's units); lower for flat thermal frames
    neighbours: int = 6  # image pairs per frame, nearest footprints in turn from 4 directions
    cross_check: bool = False  # COLMAP's mutual-nearest test before the geometric verification: the verification
    # keeps the same pairs and as many inliers without it, and matching costs less
    # (docs/decisions/0010-sift-largest-scales-sized-by-image-no-cross-check.md)
    min_footprint_overlap: float = 0.3  # pair only footprints overlapping by this share of their width
    prior_position_std_m: float | None = None  # position prior (std); None: from the survey's pose_accuracy
    refine_distortion: bool = True  # the paper estimates the RGB distortion here
    refine_focal: bool | None = None  # None: only a focal no calibration backs (cameras.yaml refine_focal: true,
    # the DJI ingest's 35 mm equivalent); a free focal drifts on flat nadir blocks with loose priors
    rounds: int = 2  # triangulate -> bundle-adjust rounds
    ba_iterations: int = 15  # per adjustment; starting from GNSS poses it converges early
    min_observations: int = 30  # a frame with fewer 3D observations failed to register
    start: str = "auto"  # recorded: triangulate from the recorded poses (RTK);
    # incremental: COLMAP's incremental mapping first, then fitted to
    # the recorded positions (consumer GNSS, gimbal angles degrees off);
    # auto: choose_start, from the survey's stated pose accuracy
    recorded_max_position_m: float = 0.3  # auto: recorded when the stated accuracy is within both
    recorded_max_attitude_deg: float = 0.5
    switch_error_px: float = 1.0  # auto: the last round's triangulation from the recorded poses above this
    switch_triangulated_share: float = 0.1  # mean reprojection error, or triangulating less of the features
    # (triangulated_share), switches to incremental mapping


# max_features left out: FEATURES_PER_MP of the image as SIFT sees it (downscaled to MAX_IMAGE_SIZE), within
# [MIN_FEATURES, MAX_FEATURES] (8,192: COLMAP's default). Matching grows with the square of the features: the
# demo's 1000x750 frames get 2,025 and lose nothing to 3,000, Brighton's 4000x2250 get 8,192, which fit better
# than 3,000 in the same time (docs/decisions/0010-sift-largest-scales-sized-by-image-no-cross-check.md).
FEATURES_PER_MP = 2700
MIN_FEATURES, MAX_FEATURES = 2000, 8192


def features_for(settings: SfmSettings, camera: Camera) -> int:
    """SIFT keypoints per image of ``camera``: the settings' ``max_features``, or by the image's size."""
    if settings.max_features is not None:
        return settings.max_features
    megapixels = camera.width * camera.height * features.sift_scale(camera.width, camera.height) ** 2 / 1e6
    return int(np.clip(round(FEATURES_PER_MP * megapixels), MIN_FEATURES, MAX_FEATURES))


MIN_PRIOR_STD_M = 0.05  # RTK fixes state a centimetre or two; tighter priors fight the images
UNSTATED_PRIOR_STD_M = 3.0  # a survey that states no accuracy: what consumer GNSS is off by


@dataclass(frozen=True)
class StartChoice:
    start: str  # recorded | incremental
    reason: str
    prior_std_m: float  # the position prior's standard deviation


def choose_start(settings: SfmSettings, accuracy: dict | None) -> StartChoice:
    """How SfM starts and how tight its position priors are, from the settings and the survey's stated
    pose accuracy (survey.pose_accuracy): recorded poses within ``recorded_max_*`` are triangulated
    from, others (consumer GNSS, or nothing stated) start from incremental mapping. The prior std is
    the stated position accuracy (at least MIN_PRIOR_STD_M) unless the settings give one."""
    if accuracy is None:
        stated, std = "the survey states no pose_accuracy", UNSTATED_PRIOR_STD_M
    else:
        stated = (
            f"the survey states {accuracy['source']} poses within {accuracy['position_m']:g} m and "
            f"{accuracy['attitude_deg']:g} deg"
        )
        std = max(accuracy.get("prior_position_m", accuracy["position_m"]), MIN_PRIOR_STD_M)
        if "prior_position_m" in accuracy:
            stated += f" ({accuracy['prior_position_m']:g} m for these frames)"
    std = settings.prior_position_std_m if settings.prior_position_std_m is not None else std
    if settings.start != "auto":
        return StartChoice(settings.start, f"start: {settings.start} is set in the config", std)
    good = (
        accuracy is not None
        and accuracy["position_m"] <= settings.recorded_max_position_m
        and accuracy["attitude_deg"] <= settings.recorded_max_attitude_deg
    )
    limits = f"{settings.recorded_max_position_m:g} m and {settings.recorded_max_attitude_deg:g} deg"
    if good:
        return StartChoice("recorded", f"auto: {stated}, within {limits}", std)
    return StartChoice(
        "incremental", f"auto: {stated}, {'not within ' + limits if accuracy else 'so GNSS is assumed'}", std
    )


def footprint_centres(frames: pd.DataFrame, camera_of) -> tuple[np.ndarray, np.ndarray]:
    """Ground point under each optical axis (at the take-off ground, z = centre - relative altitude) and
    the footprint's half width in metres."""
    centres, half_widths = [], []
    for row in frames.itertuples(index=False):
        pose, camera = pose_of(row), camera_of(row)
        axis = pose.R[2]  # the optical axis in world coordinates (third row of world-to-camera R)
        height = max(float(row.altitude_m), 1.0)
        scale = height / max(-axis[2], 0.2)  # oblique views reach further; clamp near-horizontal ones
        centres.append(pose.center + scale * axis)
        half_widths.append(height * 0.5 * min(camera.width / camera.fx, camera.height / camera.fy))
    return np.array(centres).reshape(-1, 3), np.array(half_widths)


def image_pairs(frames: pd.DataFrame, camera_of, neighbours: int, min_overlap: float) -> list[tuple[int, int]]:
    """Pairs (i < j) of frames whose ground footprints overlap by ``min_overlap`` of their width: for
    each frame up to ``neighbours``, taken nearest first in turn from four directions. Along a flight
    line the next frames are always nearest; without the turn-taking a frame would pair only within its
    own line, and a line whose priors are off (unsynchronised triggers) would stay off as a block."""
    centres, half = footprint_centres(frames, camera_of)
    if len(frames) < 2:
        return []
    xy = centres[:, :2]
    tree = cKDTree(xy)
    pairs = set()
    for i in range(len(frames)):
        near = [
            j
            for j in tree.query_ball_point(xy[i], 2.0 * (1.0 - min_overlap) * half.max())
            if j != i and np.linalg.norm(xy[j] - xy[i]) < (1.0 - min_overlap) * (half[i] + half[j])
        ]
        offsets = xy[near] - xy[i]
        sector = (np.floor((np.arctan2(offsets[:, 1], offsets[:, 0]) + np.pi / 4) / (np.pi / 2)) % 4).astype(int)
        rank = np.zeros(len(near), int)  # position within the frame's own sector, nearest first
        order = np.lexsort((np.linalg.norm(offsets, axis=1), sector))
        for k, pos in enumerate(order):
            rank[pos] = k - np.searchsorted(sector[order], sector[pos])
        for pos in np.lexsort((np.linalg.norm(offsets, axis=1), rank))[:neighbours]:
            pairs.add((min(i, near[pos]), max(i, near[pos])))
    return sorted(pairs)


def _rigid(pose: Pose) -> pycolmap.Rigid3d:
    return pycolmap.Rigid3d(pycolmap.Rotation3d(pose.R), pose.t)


def _pose(rigid: pycolmap.Rigid3d) -> Pose:
    matrix = rigid.matrix()
    return Pose(matrix[:, :3], matrix[:, 3])


def _five_term(cam: pycolmap.Camera, camera_id: str = "camera") -> Camera:
    """A COLMAP camera in our five-term model (FULL_OPENCV's rational terms fitted away)."""
    params = list(cam.params)
    if cam.model_name != "FULL_OPENCV" or not any(params[9:12]):
        return Camera.from_colmap_params(cam.model_name, cam.width, cam.height, params, camera_id)
    u, v = np.meshgrid(np.linspace(0, cam.width, 41), np.linspace(0, cam.height, 31))
    uv = np.stack([u.ravel(), v.ravel()], axis=1)  # COLMAP pixel coordinates
    xy = np.asarray(cam.cam_from_img(uv))[:, :2]
    xy_d = (uv - params[2:4]) / params[0:2]
    ok = np.isfinite(xy).all(axis=1)
    if ok.mean() < 0.9:
        raise ReconstructionError(
            f"the refined lens of camera {camera_id} is implausible (it cannot undistort "
            f"{100 * (1 - ok.mean()):.0f} % of the image); set refine_distortion: false"
        )
    dist, residual = Camera.fit_distortion(xy[ok], xy_d[ok])
    log.info("lens: rational terms fitted by k1..k3, p1, p2 (largest residual %.4f px)", residual * params[0])
    base = Camera.from_colmap_params("OPENCV", cam.width, cam.height, params[:8], camera_id)
    return dataclasses.replace(base, dist=dist)


def _five_term_params(cam: pycolmap.Camera) -> np.ndarray:
    model, params = _five_term(cam).to_colmap_params()
    return np.array(params if model == cam.model_name else params + [0.0] * (len(cam.params) - len(params)))


class SparseModel:
    """A bundle-adjusted COLMAP reconstruction keyed by our frame ids."""

    def __init__(self, reconstruction: pycolmap.Reconstruction, frame_of_name: dict[str, str]):
        self.reconstruction = reconstruction
        self.frame_of_name = frame_of_name

    @classmethod
    def read(cls, path: str | Path, frame_of_name: dict[str, str]) -> SparseModel:
        return cls(pycolmap.Reconstruction(str(path)), frame_of_name)

    def camera(self, camera_id: str = "camera") -> Camera:
        """The refined calibration in our five-term model."""
        return _five_term(next(iter(self.reconstruction.cameras.values())), camera_id)

    def poses(self) -> dict[str, Pose]:
        return {
            self.frame_of_name[img.name]: _pose(img.cam_from_world())
            for img in self.reconstruction.images.values()
            if img.has_pose
        }

    def pose_table(self) -> pd.DataFrame:
        return pose_table(self.poses())

    def observations(self) -> pd.DataFrame:
        """Per frame: 3D points observed and their mean reprojection error (pixels)."""
        rec, rows = self.reconstruction, []
        for img in rec.images.values():
            ids = [p.point3D_id for p in img.points2D if p.has_point3D()]
            errors = [rec.points3D[i].error for i in ids]
            rows.append(
                dict(
                    frame_id=self.frame_of_name[img.name],
                    observations=len(ids),
                    mean_error_px=float(np.mean(errors)) if errors else float("nan"),
                )
            )
        return pd.DataFrame(rows).sort_values("frame_id", ignore_index=True)

    def points(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Sparse xyz (N, 3) and, per frame id, the indices of the points it observes."""
        rec = self.reconstruction
        ids = np.array(sorted(rec.points3D), dtype=np.int64)
        xyz = np.array([rec.points3D[i].xyz for i in ids]).reshape(-1, 3)
        index = {int(i): k for k, i in enumerate(ids)}
        seen = {}
        for img in rec.images.values():
            seen[self.frame_of_name[img.name]] = np.array(
                [index[p.point3D_id] for p in img.points2D if p.has_point3D()], dtype=np.int64
            )
        return xyz, seen


def image_names(frames: pd.DataFrame) -> tuple[Path, list[str]]:
    """The folder above all of ``frames``' images and each image's name under it (COLMAP's image name)."""
    paths = [os.path.abspath(p) for p in frames.image_path]
    root = Path(os.path.commonpath([os.path.dirname(p) for p in paths]))
    return root, [os.path.relpath(p, root) for p in paths]


# COLMAP's RANSAC draws from a fresh random seed per run unless given one (random_seed -1), and its worker
# threads take the image pairs in no fixed order: the same survey then verified 15 of Brighton's 59 pairs
# differently from run to run (0.820-0.822 px). A seed makes a rebuild give the same model.
RANDOM_SEED = 0


def _seeded(options):
    """``options`` (pycolmap.IncrementalPipelineOptions) with the mapper's and triangulator's RANSAC seeded."""
    options.random_seed = options.mapper.random_seed = options.triangulation.random_seed = RANDOM_SEED
    return options


def _extract_and_match(
    db_path: Path, root: Path, names: list[str], camera: Camera, pairs, threads: int, settings: SfmSettings, n_features
) -> None:
    log.info("SIFT: up to %d features an image (%s)", n_features, "set" if settings.max_features else "by size")
    features.write_features(db_path, root, names, camera, n_features, settings.peak_threshold, threads)
    pairs_path = db_path.with_name("pairs.txt")
    pairs_path.write_text("".join(f"{names[i]} {names[j]}\n" for i, j in pairs))
    log.info("matching %d image pairs chosen from the pose priors", len(pairs))
    options = pycolmap.FeatureMatchingOptions(num_threads=threads)
    options.sift.cross_check = settings.cross_check
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = RANDOM_SEED
    pycolmap.match_image_pairs(
        db_path,
        options,
        pycolmap.ImportedPairingOptions(match_list_path=str(pairs_path)),
        verification,
        device=pycolmap.Device.cpu,
    )


def _posed_reconstruction(db_path: Path, poses: dict[str, Pose], camera_params=None):
    """An empty reconstruction holding the database's images at ``poses`` (by image name), with the
    database's camera or, given, refined ``camera_params``."""
    db = pycolmap.Database.open(db_path)
    try:
        cameras, images = db.read_all_cameras(), db.read_all_images()
        keypoints = {img.image_id: db.read_keypoints(img.image_id)[:, :2] for img in images}
    finally:
        db.close()
    rec = pycolmap.Reconstruction()
    for cam in cameras:
        if camera_params is not None:
            cam.params = camera_params
        rec.add_camera_with_trivial_rig(cam)
    for img in images:
        image = pycolmap.Image(
            name=img.name,
            keypoints=keypoints[img.image_id].astype(np.float64),
            camera_id=img.camera_id,
            image_id=img.image_id,
        )
        rec.add_image_with_trivial_frame(image, _rigid(poses[img.name]))
    return rec


def _pose_priors(rec: pycolmap.Reconstruction, centres: dict[str, np.ndarray], std_m: float):
    priors = []
    for img in rec.images.values():
        priors.append(
            pycolmap.PosePrior(
                position=centres[img.name],
                position_covariance=np.eye(3) * std_m**2,
                coordinate_system=pycolmap.PosePriorCoordinateSystem.CARTESIAN,
                corr_data_id=img.data_id,
            )
        )
    return priors


def _adjust(rec: pycolmap.Reconstruction, priors, settings: SfmSettings, threads: int) -> None:
    options = pycolmap.BundleAdjustmentOptions(
        refine_focal_length=bool(settings.refine_focal),
        refine_principal_point=False,
        refine_extra_params=settings.refine_distortion,
        print_summary=False,
    )
    options.ceres.loss_function_type = pycolmap.LossFunctionType.CAUCHY  # robust to remaining false matches
    options.ceres.solver_options.max_num_iterations = settings.ba_iterations
    options.ceres.solver_options.function_tolerance = 1e-7  # starts near the optimum: stop when flat
    options.ceres.solver_options.num_threads = threads
    config = pycolmap.BundleAdjustmentConfig()
    for image_id in rec.reg_image_ids():
        config.add_image(image_id)
    adjuster = pycolmap.create_pose_prior_bundle_adjuster(
        options, pycolmap.PosePriorBundleAdjustmentOptions(), config, priors, rec
    )
    summary = adjuster.solve()
    log.info("bundle adjustment: %s", summary.brief_report())


def _database(workdir: Path, key: list) -> Path:
    """The feature database, kept across runs while what it was built from is unchanged: images holding
    features and pairs holding matches are skipped, so an interrupted SfM resumes where it stopped."""
    workdir.mkdir(parents=True, exist_ok=True)
    key_path, text = workdir / "database.key.json", json.dumps(key, default=str)
    if not key_path.exists() or key_path.read_text() != text:
        for stale in (workdir / "database.db", workdir / "pairs.txt"):
            stale.unlink(missing_ok=True)
        key_path.write_text(text)
    return workdir / "database.db"


def reconstruct_sparse(
    frames: pd.DataFrame,
    camera: Camera,
    workdir: str | Path,
    settings: SfmSettings,
    threads: int = 2,
    accuracy: dict | None = None,
) -> tuple[SparseModel, StartChoice]:
    """SfM of ``frames`` (one camera) from their recorded poses (``accuracy``: the survey's stated pose
    accuracy); ``workdir`` holds the database. Returns the model and how it was started."""
    workdir = Path(workdir)
    root, names = image_names(frames)
    frame_ids = list(frames.frame_id)
    name_of_frame, frame_of_name = dict(zip(frame_ids, names)), dict(zip(names, frame_ids))
    pairs = image_pairs(frames, lambda row: camera, settings.neighbours, settings.min_footprint_overlap)
    if not pairs:
        raise ValueError(f"no overlapping image pairs among {len(frames)} frames: check the poses in the survey")
    n_features = features_for(settings, camera)
    db_path = _database(
        workdir,
        [
            str(root),
            names,
            camera.to_colmap_params(),
            pairs,
            [features.EXTRACTOR, n_features, settings.peak_threshold],
            {"cross_check": settings.cross_check},
        ],
    )
    _extract_and_match(db_path, root, names, camera, pairs, threads, settings, n_features)
    recorded = {name_of_frame[row.frame_id]: pose_of(row) for row in frames.itertuples(index=False)}
    priors_at = {name: pose.center for name, pose in recorded.items()}
    choice = choose_start(settings, accuracy)
    log.info("SfM start: %s (%s); position priors %.3g m", choice.start, choice.reason, choice.prior_std_m)
    rec, poor_fit = _rounds(db_path, root, workdir, recorded, priors_at, choice, settings, threads)
    if rec is None:  # auto's safeguard: the recorded poses fitted too badly to go on from
        choice = dataclasses.replace(choice, start="incremental", reason=poor_fit)
        rec, _ = _rounds(db_path, root, workdir, recorded, priors_at, choice, settings, threads)
    model = SparseModel(rec, frame_of_name)
    _drop_unregistered(model, settings.min_observations)
    shutil.rmtree(workdir / "triangulated", ignore_errors=True)
    return model, choice


def _rounds(
    db_path: Path,
    root: Path,
    workdir: Path,
    poses: dict[str, Pose],
    priors_at: dict[str, np.ndarray],
    choice: StartChoice,
    settings: SfmSettings,
    threads: int,
) -> tuple[pycolmap.Reconstruction | None, str]:
    """Triangulate -> adjust ``settings.rounds`` times from ``poses`` (or incremental mapping's); (None,
    why) when auto's safeguard finds the recorded poses still fitting poorly by the last round."""
    if choice.start == "incremental":
        poses = {**poses, **_incremental_poses(db_path, root, workdir, priors_at, threads, settings.refine_focal)}
    guarded = settings.start == "auto" and choice.start == "recorded"
    # The triangulator's own point-only adjustment: one pass is enough before the full adjustment.
    options = _seeded(
        pycolmap.IncrementalPipelineOptions(
            num_threads=threads, ba_global_max_refinements=1, ba_global_function_tolerance=1e-6
        )
    )
    camera_params = None
    for round_ in range(settings.rounds):
        # Each round triangulates afresh from the latest poses (COLMAP's retriangulation step).
        rec = pycolmap.triangulate_points(
            _posed_reconstruction(db_path, poses, camera_params),
            db_path,
            root,
            workdir / "triangulated",
            clear_points=True,
            options=options,
            refine_intrinsics=False,
        )
        error, share = rec.compute_mean_reprojection_error(), triangulated_share(rec)
        log.info(
            "round %d: %d points triangulated (mean reprojection error %.3f px, %.1f %% of the features); adjusting",
            round_ + 1,
            rec.num_points3D(),
            error,
            100 * share,
        )
        # The safeguard judges the last round's triangulation, from the recorded poses adjusted rounds - 1
        # times: priors metres off but as loose as the survey states converge by then (the synthetic thermal
        # frames, 1.5 m off: 2.0, 0.85, 0.43 px in three rounds), priors held too tight do not (1.46 px).
        checked = guarded and round_ == settings.rounds - 1
        if checked and (error > settings.switch_error_px or share < settings.switch_triangulated_share):
            why = (
                f"auto: {choice.reason.removeprefix('auto: ')}, but the recorded poses still fit poorly "
                f"by round {round_ + 1} ({error:.2f} px mean reprojection error, limit "
                f"{settings.switch_error_px:g}; {100 * share:.1f} % of the features triangulated, limit "
                f"{100 * settings.switch_triangulated_share:g} %): switched to incremental mapping"
            )
            log.warning("%s", why)
            return None, why
        start = _snapshot(rec)
        _adjust(rec, _pose_priors(rec, priors_at, choice.prior_std_m), settings, threads)
        try:
            # The next round starts from the five-term fit: free rational terms can wander past COLMAP's
            # plausibility bound (|k| <= 1), and the triangulator then skips every image of the camera.
            camera_params = _five_term_params(next(iter(rec.cameras.values())))
        except ReconstructionError as err:
            if not settings.refine_distortion:
                raise
            log.warning("round %d: %s; adjusting again with the lens fixed", round_ + 1, err)
            settings = dataclasses.replace(settings, refine_distortion=False)
            _restore(rec, start)
            _adjust(rec, _pose_priors(rec, priors_at, choice.prior_std_m), settings, threads)
            camera_params = _five_term_params(next(iter(rec.cameras.values())))
        poses = {img.name: _pose(img.cam_from_world()) for img in rec.images.values() if img.has_pose}
    return rec, ""


def _incremental_poses(
    db_path: Path, root: Path, workdir: Path, centres: dict[str, np.ndarray], threads: int, refine_focal: bool
) -> dict[str, Pose]:
    """Poses of COLMAP's incremental mapping (largest model), moved onto the recorded camera centres by a
    similarity: the rounds that follow then adjust them with the position priors as usual."""
    options = _seeded(pycolmap.IncrementalPipelineOptions(num_threads=threads))
    options.ba_refine_focal_length = bool(refine_focal)  # as calibrated unless no calibration backs it
    options.ba_refine_principal_point = False
    options.ba_refine_extra_params = False
    models = pycolmap.incremental_mapping(db_path, root, workdir / "mapped", options)
    shutil.rmtree(workdir / "mapped", ignore_errors=True)
    if not models:
        raise ReconstructionError("incremental mapping found no initial image pair: check overlap and texture")
    rec = max(models.values(), key=lambda r: r.num_reg_images())
    names = [img.name for img in rec.images.values() if img.has_pose]
    if len(names) < 3:
        raise ReconstructionError(f"incremental mapping registered {len(names)} images: too few to fit to GNSS")
    mapped = {img.name: _pose(img.cam_from_world()) for img in rec.images.values() if img.has_pose}
    source, target = np.array([mapped[n].center for n in names]), np.array([centres[n] for n in names])
    to_gnss = Similarity.fit(source, target)
    residual = np.linalg.norm(to_gnss.apply(source) - target, axis=1)
    log.info(
        "incremental mapping: %d images registered; fitted to the recorded positions (scale %.4f, "
        "median residual %.2f m)",
        len(names),
        to_gnss.scale,
        float(np.median(residual)),
    )
    return {n: to_gnss.move(p) for n, p in mapped.items()}


def _snapshot(rec: pycolmap.Reconstruction) -> tuple:
    """Camera parameters, poses and points before an adjustment, to return to if it diverges."""
    return (
        np.array(next(iter(rec.cameras.values())).params, copy=True),
        {i: img.cam_from_world() for i, img in rec.images.items()},
        {i: np.array(p.xyz, copy=True) for i, p in rec.points3D.items()},
    )


def _restore(rec: pycolmap.Reconstruction, snapshot: tuple) -> None:
    params, poses, points = snapshot
    next(iter(rec.cameras.values())).params = params
    for image_id, pose in poses.items():
        image = rec.images[image_id]
        rec.frame(image.frame_id).set_cam_from_world(image.camera_id, pose)
    for point_id, xyz in points.items():
        rec.points3D[point_id].xyz = xyz


def _drop_unregistered(model: SparseModel, min_observations: int) -> None:
    """Deregister frames with too few observations (reported by name; they get no refined pose)."""
    obs = model.observations()
    failed = obs[obs.observations < min_observations]
    rec = model.reconstruction
    name_of = {v: k for k, v in model.frame_of_name.items()}
    for frame_id in failed.frame_id:
        image = rec.find_image_with_name(name_of[frame_id])
        rec.deregister_frame(image.frame_id)
        log.warning(
            "frame %s failed to register (%d observations < %d); it is left out",
            frame_id,
            int(obs.set_index("frame_id").observations[frame_id]),
            min_observations,
        )


def triangulated_share(rec: pycolmap.Reconstruction) -> float:
    """Share of the registered frames' features that observe a 3D point (mean over frames): points per
    frame in proportion to what the frame offers, so small and large images compare."""
    shares = [
        img.num_points3D / img.num_points2D() for img in rec.images.values() if img.has_pose and img.num_points2D()
    ]
    return float(np.mean(shares)) if shares else 0.0


def sparse_quality(model: SparseModel, frames: pd.DataFrame, report: pd.DataFrame) -> dict:
    """The figures the quality gates judge a sparse model by (segfly.recon.gates)."""
    rec, refined = model.reconstruction, model.poses()
    recorded = {row.frame_id: pose_of(row).center for row in frames.itertuples(index=False)}
    ids = [f for f in refined if f in recorded]
    residual = float("nan")
    if len(ids) >= 3:  # how far the refined block departs from the recorded one beyond a similarity
        source, target = np.array([refined[f].center for f in ids]), np.array([recorded[f] for f in ids])
        residual = float(np.median(np.linalg.norm(Similarity.fit(source, target).apply(source) - target, axis=1)))
    return {
        "frames": int(len(report)),
        "registered": int(report.registered.sum()),
        "registered_share": round(float(report.registered.mean()) if len(report) else 0.0, 4),
        "points": int(rec.num_points3D()),
        "points_per_frame": round(rec.num_points3D() / max(int(report.registered.sum()), 1), 1),
        "triangulated_share": round(triangulated_share(rec), 4),
        "mean_reprojection_error_px": round(float(rec.compute_mean_reprojection_error()), 4),
        "pose_residual_m": round(residual, 4),
    }


def _attempt(frames, camera, work_dir, settings, threads, accuracy):
    """One SfM run: the model, how it started, its per-frame report and the figures its gates judge."""
    model, choice = reconstruct_sparse(frames, camera, work_dir, settings, threads, accuracy)
    report = model.observations()
    report["registered"] = report.observations >= settings.min_observations
    return model, choice, report, sparse_quality(model, frames, report)


def write_sparse(
    frames: pd.DataFrame,
    cameras: dict[str, Camera],
    modality: str,
    out_dir: str | Path,
    work_dir: str | Path,
    settings: SfmSettings,
    threads: int = 2,
    min_registered: float = 0.5,
    accuracy: dict | None = None,
    untrusted: set[str] = frozenset(),
    gates: GateSettings | None = None,
) -> pd.DataFrame:
    """The sparse stage's outputs for one modality of a scene: ``model/`` (COLMAP binary),
    ``poses.parquet`` (refined, registered frames only), ``cameras.yaml`` (the survey's cameras with
    this modality's refined), ``report`` (.parquet/.md: how SfM started and why, every attempt's figures,
    observations per frame, failures named) and ``summary.yaml`` (the start, the figures the quality gates
    judge, the attempts). ``accuracy``: the survey's stated pose accuracy (survey.pose_accuracy), which
    ``start: auto`` and the position priors follow. ``untrusted``: the camera ids whose focal no calibration
    backs (survey.focal_to_refine), refined where ``settings.refine_focal`` is None. ``gates``: a model that
    misses them is made once more with what segfly can change (segfly.recon.healing); None: no retry.

    Raises ReconstructionError when fewer than ``min_registered`` of the frames register.
    """
    out_dir = Path(out_dir)
    frames = frames[frames.modality == modality].reset_index(drop=True)
    camera_ids = sorted(set(frames.camera_id))
    if len(camera_ids) != 1:
        raise ReconstructionError(
            f"{modality} frames use {len(camera_ids)} cameras {camera_ids}; "
            "the sparse stage reconstructs one camera per modality"
        )
    camera = cameras[camera_ids[0]]
    if settings.refine_focal is None:
        settings = dataclasses.replace(settings, refine_focal=camera_ids[0] in untrusted)
    if settings.refine_focal:
        why = "no calibration backs it" if camera_ids[0] in untrusted else "refine_focal: true"
        log.info("%s: the focal of camera %s is refined (%s)", modality, camera_ids[0], why)
    model, choice, report, quality = _attempt(frames, camera, work_dir, settings, threads, accuracy)
    attempts = [{"attempt": "as configured", **quality}]
    remedy = sparse_remedy(settings, quality, gates, features_for(settings, camera)) if gates else None
    if remedy and failures(quality, gates):
        log.warning(
            "%s: SfM missed its gates (%s); once more with %s", modality, "; ".join(failures(quality, gates)), remedy[1]
        )
        second = _attempt(frames, camera, work_dir, remedy[0], threads, accuracy)
        attempts.append({"attempt": remedy[1], **second[3]})
        if better(quality, second[3], gates) is second[3]:
            model, choice, report, quality = second
    share = report.registered.mean() if len(report) else 0.0
    if share < min_registered:
        failed = list(report.frame_id[~report.registered])
        raise ReconstructionError(
            f"{modality}: only {report.registered.sum()} of {len(report)} frames registered "
            f"(failed: {failed[:10]}{' ...' if len(failed) > 10 else ''}); too few matches: "
            "check image overlap, texture and the recorded poses"
            + (f" (tried again with {remedy[1]})" if len(attempts) > 1 else "")
        )
    refined = dict(cameras)
    refined[camera_ids[0]] = model.camera(camera_ids[0])
    write_parquet(out_dir / "poses.parquet", model.pose_table())
    write_cameras(out_dir / "cameras.yaml", refined)
    write_yaml(
        out_dir / "summary.yaml",
        {
            "modality": modality,
            "start": choice.start,
            "reason": choice.reason,
            "prior_position_std_m": choice.prior_std_m,
            **quality,
            "attempts": [a["attempt"] for a in attempts],
        },
    )
    write_parquet(out_dir / "report.parquet", report)
    write_text(
        out_dir / "report.md",
        f"SfM start: {choice.start} ({choice.reason}); position priors "
        f"{choice.prior_std_m:g} m.\n\n## Attempts\n\n"
        + markdown_table(pd.DataFrame(attempts))
        + "\n## Frames\n\n"
        + markdown_table(report),
    )
    model_dir = out_dir / "model"
    staging = out_dir / ".model.partial"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    model.reconstruction.write(staging)
    shutil.rmtree(model_dir, ignore_errors=True)
    staging.rename(model_dir)
    log.info(
        "%s: %d of %d frames registered, %d points (%.0f per frame), mean reprojection error %.3f px, "
        "refined centres %.3f m (median) from the recorded after a similarity",
        modality,
        quality["registered"],
        quality["frames"],
        quality["points"],
        quality["points_per_frame"],
        quality["mean_reprojection_error_px"],
        quality["pose_residual_m"],
    )
    return report


class ReconstructionError(RuntimeError):
    pass
