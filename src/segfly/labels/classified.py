"""A classified point cloud as the label source (``semantic.source: cloud``): read, map, place, align, write.

Many users already hold a classified cloud (OpenDroneMap's ``pc-classify``, CloudCompare, a LiDAR
survey): LAS/LAZ with ASPRS class codes, or a PLY with a ``label`` property. Its codes become taxonomy
classes through a table in config (codes it does not name become unlabeled, 0, and are named with their
counts in the log). Its coordinates go from their CRS (the LAS header's, or the one config gives, after
adding config's ``offset`` for clouds kept in local coordinates) through WGS84 into the survey's ENU
world (``survey.yaml``); ``crs: world`` says they are already there. Rigid ICP against the survey's own
reconstructed cloud (``segfly.geometry.icp``) then takes up the GPS georeference's metres and the small
rotation of grid north, from that start. The result is written as lifting writes its semantic cloud, so
rendering's four stages take it unchanged.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from segfly.base.camera import Similarity, rotation_angle_deg
from segfly.base.geodesy import EnuFrame
from segfly.base.io import write_table
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.cloud import CloudError, read_ply, write_ply
from segfly.geometry.icp import Alignment, IcpSettings, RegistrationError, align
from segfly.recon.compare import footprint_mask

log = logging.getLogger(__name__)

WORLD = "world"  # crs value: coordinates already in the survey's world frame
# From the CRS start the GPS georeference leaves metres (not tens) and grid north a fraction of a degree.
# The survey's dense cloud is noisier than a classified one: on Brighton the inlier RMSE within 0.9 m
# (3 x the 0.3 m level) is 0.24 m at fitness 0.91, for clouds that agree to a median 0.07 m.
ICP = IcpSettings(
    voxels_m=(2.0, 0.8, 0.3),
    scale=False,
    min_fitness=0.6,
    max_rmse_m=0.35,
    max_translation_m=20.0,
    max_rotation_deg=3.0,
)


class ClassifiedCloudError(ValueError):
    """Bad classified-cloud input; the message starts with the file."""


@dataclass(frozen=True)
class CloudSource:
    """One scene's classified cloud as config gives it (``semantic.clouds.<scene>``): a file, or the semantic cloud
    of another scene of the sheet (``scene``: an RGB flight of the same site labelling a thermal-only one)."""

    path: str
    classes: dict  # class code -> taxonomy class name
    scene: str = ""  # another scene whose semantic cloud this is (its world frame, its taxonomy ids)
    crs: str | None = None  # None: the LAS header's; "world": the survey's own frame
    offset: tuple = (0.0, 0.0, 0.0)  # added to the coordinates before the CRS applies
    min_overlap: float = 0.3  # footprint overlap with the survey cloud (check_overlap)
    footprint_cell_m: float = 2.0
    icp: dict = field(default_factory=dict)  # IcpSettings overrides

    def icp_settings(self) -> IcpSettings:
        return IcpSettings(**{**ICP.__dict__, **self.icp, "voxels_m": tuple(self.icp.get("voxels_m", ICP.voxels_m))})


@dataclass
class ClassifiedCloud:
    path: Path
    xyz: np.ndarray  # (N, 3) float64, in the file's coordinates
    codes: np.ndarray  # (N,) class codes
    crs: object | None  # pyproj.CRS from the header, or None


def read_classified(path: str | Path) -> ClassifiedCloud:
    """xyz, class codes and header CRS of a LAS/LAZ (``classification``) or PLY (``label``) cloud."""
    path = Path(path)
    if not path.is_file():
        raise ClassifiedCloudError(f"{path}: classified cloud not found")
    if path.suffix.lower() in (".las", ".laz"):
        return _read_las(path)
    if path.suffix.lower() == ".ply":
        try:
            ply = read_ply(path)
        except CloudError as err:
            raise ClassifiedCloudError(str(err)) from err
        if "label" not in ply:
            raise ClassifiedCloudError(
                f"{path}: PLY has no 'label' vertex property (properties: {sorted(k for k in ply if k != 'xyz')})"
            )
        return ClassifiedCloud(path, ply["xyz"], np.asarray(ply["label"]).astype(np.int64), None)
    raise ClassifiedCloudError(f"{path}: not a LAS, LAZ or PLY file")


def _read_las(path: Path) -> ClassifiedCloud:
    import laspy

    try:
        las = laspy.read(path)
    except Exception as err:  # laspy raises its own errors and OSError alike
        raise ClassifiedCloudError(f"{path}: cannot read LAS/LAZ: {err}") from err
    try:
        crs = las.header.parse_crs()
    except Exception as err:
        raise ClassifiedCloudError(f"{path}: the CRS in the LAS header cannot be parsed: {err}") from err
    xyz = np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)]).astype(np.float64)
    return ClassifiedCloud(path, xyz, np.asarray(las.classification).astype(np.int64), crs)


def map_classes(
    codes: np.ndarray, table: dict, taxonomy: Taxonomy, source: str = "<cloud>"
) -> tuple[np.ndarray, dict[int, int]]:
    """Taxonomy ids of ``codes`` through ``table`` (code -> class name); unnamed codes -> unlabeled.

    Returns the labels and {code: points} of the codes the table does not name."""
    lut = np.full(int(max(codes.max(initial=0), max(map(int, table), default=0))) + 1, taxonomy.unlabeled_id, np.uint8)
    for code, name in table.items():
        if name not in {c.name for c in taxonomy.classes}:
            raise ClassifiedCloudError(
                f"{source}: the class table maps code {code} to {name!r}, which is not a class of {taxonomy.source}"
            )
        lut[int(code)] = taxonomy.id_of(name)
    labels = lut[codes]
    named = np.isin(codes, [int(c) for c in table])
    found, counts = np.unique(codes[~named], return_counts=True)
    unmapped = {int(c): int(n) for c, n in zip(found, counts)}
    if unmapped:
        log.warning(
            "%s: class codes not in the class table become unlabeled (0): %s",
            source,
            ", ".join(f"{c}: {n} points" for c, n in unmapped.items()),
        )
    return labels, unmapped


def survey_frame(survey_meta: dict, source: str = "survey.yaml") -> EnuFrame | None:
    """The survey's geodetic ENU world frame from ``survey.yaml`` (the DJI ingest's ``ENU`` origin, or the
    synthetic generator's ``local_enu`` ``origin_wgs84``), or None where it keeps no origin."""
    frame = survey_meta.get("world_frame") or {}
    if frame.get("type") == "ENU" and "origin_latitude_deg" in frame:
        return EnuFrame(
            float(frame["origin_latitude_deg"]), float(frame["origin_longitude_deg"]), float(frame["origin_height_m"])
        )
    origin = frame.get("origin_wgs84") if frame.get("type") == "local_enu" else None
    if isinstance(origin, dict) and {"lat", "lon", "height_m"} <= set(origin):
        return EnuFrame(float(origin["lat"]), float(origin["lon"]), float(origin["height_m"]))
    return None


def to_world(
    cloud: ClassifiedCloud, source: CloudSource, frame: EnuFrame | None, source_frame: EnuFrame | None = None
) -> np.ndarray:
    """The cloud's points in the survey's world frame (the start ICP refines); ``source_frame``: the world frame
    of the survey another scene's cloud lies in (through WGS84 into this one's)."""
    if source_frame is not None:
        if frame is None:
            raise ClassifiedCloudError(
                f"{cloud.path}: scene {source.scene}'s cloud can be placed only on a survey that keeps its geodetic "
                "world frame (survey.yaml world_frame)"
            )
        return frame.from_geodetic(*source_frame.to_geodetic(cloud.xyz + np.asarray(source.offset, np.float64)))
    crs = source.crs or cloud.crs
    if crs is None:
        raise ClassifiedCloudError(
            f"{cloud.path}: no CRS: the file's header has none and config gives none; set its CRS (e.g. "
            f"crs: EPSG:32615, with offset: [x, y, z] for local coordinates) or crs: {WORLD} if it already "
            f"is in the survey's world frame"
        )
    xyz = cloud.xyz + np.asarray(source.offset, np.float64)
    if str(crs) == WORLD:
        return xyz
    if frame is None:
        raise ClassifiedCloudError(
            f"{cloud.path}: CRS {crs} given, but the survey keeps no geodetic world "
            f"frame (survey.yaml world_frame); only crs: {WORLD} can place it"
        )
    return enu_from_crs(xyz, crs, frame, str(cloud.path))


def enu_from_crs(xyz: np.ndarray, crs, frame: EnuFrame, source: str = "<cloud>") -> np.ndarray:
    """Points of ``crs`` (heights taken as ellipsoidal where it has no vertical datum) in ``frame``."""
    import pyproj

    try:
        crs = pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError as err:
        raise ClassifiedCloudError(f"{source}: unknown CRS {crs!r}: {err}") from err
    to_wgs84 = pyproj.Transformer.from_crs(crs, pyproj.CRS("EPSG:4979"), always_xy=True)
    lon, lat, h = to_wgs84.transform(xyz[:, 0], xyz[:, 1], xyz[:, 2])
    if not np.all(np.isfinite(lat)):
        raise ClassifiedCloudError(f"{source}: coordinates are outside the valid area of {crs.name}")
    return frame.from_geodetic(np.asarray(lat), np.asarray(lon), np.asarray(h))


def _bounds(xyz: np.ndarray) -> str:
    lo, hi = xyz[:, :2].min(0), xyz[:, :2].max(0)
    return f"x {lo[0]:.1f}..{hi[0]:.1f} m, y {lo[1]:.1f}..{hi[1]:.1f} m"


def check_overlap(world_xyz: np.ndarray, survey_xyz: np.ndarray, source: CloudSource) -> np.ndarray:
    """Mask of the cloud's points over the survey cloud's ground footprint; refuses too little overlap.

    Overlap is the larger of the two shares (the cloud's points over the survey's footprint, the survey's
    points over the cloud's), so a cloud of part of the survey, or of more than it, passes."""
    over = footprint_mask(survey_xyz, world_xyz, source.footprint_cell_m)
    share = max(over.mean(), footprint_mask(world_xyz, survey_xyz, source.footprint_cell_m).mean())
    if share < source.min_overlap:
        raise ClassifiedCloudError(
            f"{source.path}: does not overlap the survey: {share:.1%} overlap of the two ground footprints "
            f"(at least {source.min_overlap:.0%} needed); in the survey's world frame it spans {_bounds(world_xyz)}, "
            f"the survey cloud {_bounds(survey_xyz)} (check crs and offset)"
        )
    return over


def fit_to_survey(world_xyz: np.ndarray, survey_xyz: np.ndarray, source: CloudSource, over: np.ndarray) -> Alignment:
    """Rigid ICP of the cloud's overlapping points onto the survey cloud; a fit that fails is refused."""
    settings = source.icp_settings()
    try:
        alignment = align(world_xyz[over], survey_xyz, settings)
    except RegistrationError as err:
        raise ClassifiedCloudError(f"{source.path}: ICP against the survey cloud failed: {err}") from err
    problems = alignment.problems(settings)
    if problems:
        raise ClassifiedCloudError(f"{source.path}: ICP against the survey cloud failed: " + "; ".join(problems))
    return alignment


def alignment_summary(alignment: Alignment) -> dict:
    T: Similarity = alignment.transform
    return {
        "icp_fitness": alignment.fitness,
        "icp_rmse_m": alignment.rmse_m,
        "shift_m": float(np.linalg.norm(T.t)),
        "shift_x_m": float(T.t[0]),
        "shift_y_m": float(T.t[1]),
        "shift_z_m": float(T.t[2]),
        "rotation_deg": rotation_angle_deg(T.R),
    }


def place_classified(
    source: CloudSource,
    survey_meta: dict,
    survey_xyz: np.ndarray,
    taxonomy: Taxonomy,
    source_meta: dict | None = None,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """(xyz in the survey's world, taxonomy labels, figures) of ``source``: every step above in order;
    ``source_meta``: the survey.yaml of the scene whose cloud it is (``source.scene``)."""
    cloud = read_classified(source.path)
    labels, unmapped = map_classes(cloud.codes, source.classes, taxonomy, str(cloud.path))
    source_frame = survey_frame(source_meta) if source_meta is not None else None
    if source_meta is not None and source_frame is None:
        raise ClassifiedCloudError(f"{cloud.path}: scene {source.scene} keeps no geodetic world frame to place it from")
    world = to_world(cloud, source, survey_frame(survey_meta), source_frame)
    over = check_overlap(world, survey_xyz, source)
    alignment = fit_to_survey(world, survey_xyz, source, over)
    xyz = alignment.transform.apply(world)
    figures = {
        "points": len(xyz),
        "points_over_survey": float(over.mean()),
        **alignment_summary(alignment),
        "unmapped_points": int(sum(unmapped.values())),
        "unmapped_codes": ", ".join(f"{c}: {n}" for c, n in unmapped.items()),
    }
    log.info(
        "%s: %d points placed on the survey cloud: %s",
        cloud.path,
        len(xyz),
        ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in figures.items()),
    )
    return xyz, labels, figures


def write_semantic_cloud(path: str | Path, xyz: np.ndarray, labels: np.ndarray) -> None:
    """The semantic cloud as lifting writes it (float32 xyz, uint8 label)."""
    write_ply(path, xyz, label=labels)


def build_semantic_cloud(
    source: CloudSource,
    survey_meta: dict,
    survey_xyz: np.ndarray,
    taxonomy: Taxonomy,
    cloud_path: str | Path,
    report_stem: str | Path,
    scene: str,
    source_meta: dict | None = None,
) -> dict:
    """Place ``source`` on the survey and write its semantic cloud and figures (nothing when it fails)."""
    xyz, labels, figures = place_classified(source, survey_meta, survey_xyz, taxonomy, source_meta)
    counts = np.bincount(labels, minlength=256)
    figures.update({f"points_{taxonomy.name_of(i)}": int(counts[i]) for i in np.flatnonzero(counts)})
    write_semantic_cloud(cloud_path, xyz, labels)
    write_table(report_stem, pd.DataFrame([{"scene": scene, "source": str(source.path), **figures}]))
    return figures
