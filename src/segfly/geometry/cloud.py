"""Point clouds on disk: PLY (float32 xyz, optional uint8 label, float32 normals, uint8 colours) and a
visibility sidecar (which frames see each point) as CSR arrays in ``.npz``.

The PLY is binary little-endian with one ``vertex`` element, readable by open3d and CloudCompare;
the reader also takes ASCII PLY and any scalar vertex properties.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from segfly.base.io import atomic_output, write_npz

_PLY_TYPES = {
    "char": "i1",
    "uchar": "u1",
    "int8": "i1",
    "uint8": "u1",
    "short": "i2",
    "ushort": "u2",
    "int16": "i2",
    "uint16": "u2",
    "int": "i4",
    "uint": "u4",
    "int32": "i4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


class CloudError(ValueError):
    pass


def write_ply(
    path: str | Path,
    xyz: np.ndarray,
    label: np.ndarray | None = None,
    normals: np.ndarray | None = None,
    colors: np.ndarray | None = None,
    extra: dict[str, np.ndarray] | None = None,
) -> None:
    """``extra``: more per-point properties by name (float32, uint8 or uint16 arrays), after the label."""
    xyz = np.asarray(xyz)
    extra = extra or {}
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if normals is not None:
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
    if colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    if label is not None:
        fields += [("label", "u1")]
    fields += [(name, np.asarray(values).dtype.newbyteorder("<").str) for name, values in extra.items()]
    data = np.empty(len(xyz), dtype=fields)
    data["x"], data["y"], data["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    if normals is not None:
        data["nx"], data["ny"], data["nz"] = normals[:, 0], normals[:, 1], normals[:, 2]
    if colors is not None:
        data["red"], data["green"], data["blue"] = colors[:, 0], colors[:, 1], colors[:, 2]
    if label is not None:
        data["label"] = label
    for name, values in extra.items():
        data[name] = values
    ply_names = {"<f4": "float", "u1": "uchar", "|u1": "uchar", "<u2": "ushort"}
    header = ["ply", "format binary_little_endian 1.0", "comment written by segfly", f"element vertex {len(xyz)}"]
    header += [f"property {ply_names[t]} {name}" for name, t in fields] + ["end_header"]
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(("\n".join(header) + "\n").encode("ascii"))
            f.write(data.tobytes())


def read_ply_header(f, path: str | Path) -> tuple[str, int, list[tuple[str, str]]]:
    """(format, vertex count, vertex properties as (name, numpy type)) of the PLY file open as ``f``, which is
    left at the first byte of the data."""
    if f.readline().strip() != b"ply":
        raise CloudError(f"{path}: not a PLY file")
    fmt, count, props, element = None, 0, [], None
    while True:
        line = f.readline()
        if not line:
            raise CloudError(f"{path}: PLY header has no end_header")
        words = line.decode("ascii", "replace").split()
        if not words:
            continue
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            element = words[1]
            if element == "vertex":
                count = int(words[2])
        elif words[0] == "property" and element == "vertex":
            if words[1] == "list":
                raise CloudError(f"{path}: list properties on vertices are not supported")
            props.append((words[2], _PLY_TYPES[words[1]]))
        elif words[0] == "end_header":
            return fmt, count, props


def read_ply(path: str | Path) -> dict[str, np.ndarray]:
    """Vertex properties of a PLY file: ``xyz`` (N, 3) float64 plus every other property by name."""
    path = Path(path)
    with open(path, "rb") as f:
        fmt, count, props = read_ply_header(f, path)
        if fmt == "binary_little_endian":
            dtype = np.dtype([(n, "<" + t) for n, t in props])
            buffer = f.read(count * dtype.itemsize)
            if len(buffer) < count * dtype.itemsize:
                raise CloudError(
                    f"{path}: cut short ({len(buffer) // dtype.itemsize:,} of the {count:,} points its header "
                    "names): rebuild it (delete it and rerun)"
                )
            data = np.frombuffer(buffer, dtype=dtype, count=count)
        elif fmt == "ascii":
            table = np.loadtxt(f, max_rows=count, ndmin=2)
            data = np.empty(count, dtype=[(n, t) for n, t in props])
            for k, (n, _) in enumerate(props):
                data[n] = table[:, k]
        else:
            raise CloudError(f"{path}: PLY format {fmt!r} is not supported (binary_little_endian or ascii)")
    names = [n for n, _ in props]
    if not {"x", "y", "z"} <= set(names):
        raise CloudError(f"{path}: vertices need x, y and z properties")
    out = {"xyz": np.stack([data["x"], data["y"], data["z"]], axis=1).astype(np.float64)}
    out.update({n: np.asarray(data[n]) for n in names if n not in ("x", "y", "z")})
    return out


@dataclass
class Visibility:
    """Which frames see each point: frames ``frame_ids[indices[indptr[i]:indptr[i+1]]]`` see point i."""

    indptr: np.ndarray
    indices: np.ndarray
    frame_ids: np.ndarray

    @classmethod
    def from_pairs(cls, points: np.ndarray, frames: np.ndarray, n_points: int, frame_ids) -> Visibility:
        """From (point, frame index) pairs, in any order and with repeats."""
        # One int64 key a pair, sorted once: faster than a lexsort of the two (docs/decisions/0005-array-steps.md).
        n_frames = max(len(frame_ids), int(frames.max()) + 1 if len(frames) else 1)
        key = np.sort(points.astype(np.int64) * n_frames + frames)
        key = key[np.r_[True, key[1:] != key[:-1]]] if len(key) else key
        points, frames = np.divmod(key, n_frames)
        indptr = np.zeros(n_points + 1, np.int64)
        indptr[1:] = np.cumsum(np.bincount(points, minlength=n_points))
        return cls(indptr, frames.astype(np.int32), np.asarray(frame_ids, dtype=str))

    @classmethod
    def concatenate(cls, parts: list[Visibility]) -> Visibility:
        """The points of ``parts`` (over the same frames) one after the other."""
        offsets = np.cumsum([0] + [p.indptr[-1] for p in parts[:-1]])
        indptr = np.concatenate([[0]] + [p.indptr[1:] + o for p, o in zip(parts, offsets)])
        return cls(indptr.astype(np.int64), np.concatenate([p.indices for p in parts]), parts[0].frame_ids)

    def seen_by(self, frame_index: int) -> np.ndarray:
        """Indices of the points that frame ``frame_index`` sees."""
        rows = np.repeat(np.arange(len(self.indptr) - 1), np.diff(self.indptr))
        return rows[self.indices == frame_index]

    def save(self, path: str | Path) -> None:
        # Frame indices as uint16 where they fit (below 65,536): half the bytes to deflate and to store.
        narrow = np.uint16 if self.indices.size == 0 or self.indices.max() < 1 << 16 else np.int32
        write_npz(path, indptr=self.indptr, indices=self.indices.astype(narrow), frame_ids=self.frame_ids)

    @classmethod
    def load(cls, path: str | Path) -> Visibility:
        with np.load(path) as z:
            return cls(z["indptr"], z["indices"].astype(np.int32), z["frame_ids"])


def voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """One int64 key per point naming its voxel (|coordinates| < 100 km)."""
    cells = np.floor(points / voxel).astype(np.int64) + (1 << 20)
    return (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]


def voxel_mean(
    points: np.ndarray,
    owners: np.ndarray,
    voxel: float,
    frame_ids,
    min_views: int = 1,
    weights: np.ndarray | None = None,
):
    """Average samples per voxel, as MVS fusion does: (xyz (N, 3), Visibility, voxel of each sample).

    ``owners`` names the frame (index into ``frame_ids``) each sample came from; ``weights`` (default
    1) counts how many raw samples a sample stands for (a frame's own per-voxel mean); a voxel
    sampled by fewer than ``min_views`` frames is dropped (its samples get voxel -1).
    """
    weights = np.ones(len(points)) if weights is None else np.asarray(weights, np.float64)
    unique, voxel_of = np.unique(voxel_keys(points, voxel), return_inverse=True)
    counts = np.bincount(voxel_of, weights, minlength=len(unique))
    xyz = np.stack([np.bincount(voxel_of, points[:, a] * weights, len(unique)) for a in range(3)], axis=1)
    xyz /= counts[:, None]
    visibility = Visibility.from_pairs(voxel_of, owners, len(unique), frame_ids)
    views = np.diff(visibility.indptr)
    keep = views >= min_views
    new_index = np.where(keep, np.cumsum(keep) - 1, -1)
    # The kept voxels' pairs, already unique and in (voxel, frame) order: sliced, not sorted again.
    indptr = np.zeros(int(keep.sum()) + 1, np.int64)
    np.cumsum(views[keep], out=indptr[1:])
    visibility = Visibility(indptr, visibility.indices[np.repeat(keep, views)], visibility.frame_ids)
    return xyz[keep], visibility, new_index[voxel_of]
