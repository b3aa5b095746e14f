"""A seeded, procedurally generated world: terrain with a 2D class layout, and objects as meshes.

The world frame is metric and local, z up; the flown area is ``[0, size] x [0, size]`` and the
terrain extends ``margin`` metres beyond it so oblique views at the edges still see ground.

Ground classes live in a raster (``layout``, 10 cm cells) looked up at each ray hit, so road edges
are sharp whatever the terrain mesh resolution; everything standing on the ground (buildings,
trees, vehicles, ...) is a mesh whose triangles carry their class id and albedo.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import yaml

from segfly.base.io import write_npz
from segfly.base.taxonomy import Taxonomy
from segfly.synth import shapes

MATERIALS = yaml.safe_load((Path(__file__).parent / "materials.yaml").read_text())


@dataclass
class Raster:
    """A north-up grid over the world: cell (row i, col j) has its centre at
    ``(x0 + (j + 0.5) res, y0 + (i + 0.5) res)``."""

    data: np.ndarray
    x0: float
    y0: float
    res: float

    def cell_coords(self, x, y):
        """Continuous (col, row) coordinates of world points, in cv2.remap's convention."""
        return (np.asarray(x) - self.x0) / self.res - 0.5, (np.asarray(y) - self.y0) / self.res - 0.5

    def sample(self, x, y, interpolation=cv2.INTER_NEAREST, border=0):
        """Raster values at world points (any shape), via cv2.remap."""
        shape = np.shape(x)
        col, row = (np.ravel(c).astype(np.float32) for c in self.cell_coords(x, y))
        # cv2.remap takes 2D maps with sides below 32767: fold the points into rows of 4096.
        pad = -len(col) % 4096
        col, row = (np.pad(c, (0, pad)).reshape(-1, 4096) for c in (col, row))
        out = cv2.remap(self.data, col, row, interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=border)
        return out.ravel()[: out.size - pad].reshape(shape)

    def grid(self):
        n_rows, n_cols = self.data.shape[:2]
        x = self.x0 + (np.arange(n_cols, dtype=np.float32) + 0.5) * self.res
        y = self.y0 + (np.arange(n_rows, dtype=np.float32) + 0.5) * self.res
        return np.meshgrid(x, y)


@dataclass
class MeshBuilder:
    """Accumulates triangles with a class id and an albedo per triangle."""

    vertices: list = field(default_factory=list)
    triangles: list = field(default_factory=list)
    classes: list = field(default_factory=list)
    albedo: list = field(default_factory=list)
    count: int = 0

    def add(self, mesh, class_id: int, albedo):
        v, t = mesh
        self.vertices.append(np.asarray(v, np.float64))
        self.triangles.append(np.asarray(t, np.int64) + self.count)
        self.classes.append(np.full(len(t), class_id, np.uint8))
        self.albedo.append(np.tile(np.asarray(albedo, np.float32), (len(t), 1)))
        self.count += len(v)

    def arrays(self):
        return (
            np.concatenate(self.vertices),
            np.concatenate(self.triangles).astype(np.int32),
            np.concatenate(self.classes),
            np.concatenate(self.albedo),
        )


@dataclass
class World:
    size: float
    margin: float
    seed: int
    layout: Raster  # uint8 class ids of the ground surface
    markings: Raster  # uint8 1 where paint (road lines, parking bays) brightens the ground
    heights: Raster  # float32 terrain height, sampled at its cell centres
    terrain_vertices: np.ndarray
    terrain_triangles: np.ndarray
    object_vertices: np.ndarray
    object_triangles: np.ndarray
    object_classes: np.ndarray
    object_albedo: np.ndarray
    texture: Raster  # uint8 world-anchored texture, 128 = neutral
    counts: dict

    def terrain_height(self, x, y):
        return self.heights.sample(x, y, cv2.INTER_LINEAR)

    def save(self, path: Path) -> None:
        """Write the true geometry (meshes, layout) for evaluation; textures are re-derived from the seed."""
        write_npz(
            path,
            size=self.size,
            margin=self.margin,
            seed=self.seed,
            layout=self.layout.data,
            layout_origin=[self.layout.x0, self.layout.y0, self.layout.res],
            terrain_vertices=self.terrain_vertices,
            terrain_triangles=self.terrain_triangles,
            object_vertices=self.object_vertices,
            object_triangles=self.object_triangles,
            object_classes=self.object_classes,
        )


# --------------------------------------------------------------------------- noise
def smooth_noise(rng: np.random.Generator, shape, cell: float, res: float) -> np.ndarray:
    """Zero-mean, unit-variance value noise with features of about ``cell`` metres on a ``res`` grid."""
    coarse = (max(2, int(shape[0] * res / cell) + 3), max(2, int(shape[1] * res / cell) + 3))
    grid = rng.standard_normal(coarse).astype(np.float32)
    out = cv2.resize(grid, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
    return (out - out.mean()) / (out.std() + 1e-9)


def fractal_noise(rng, shape, res, cells=(0.15, 0.5, 2.0, 8.0), weights=(0.35, 0.3, 0.2, 0.15)):
    total = sum(w * smooth_noise(rng, shape, c, res) for c, w in zip(cells, weights))
    return total / np.sqrt(sum(w * w for w in weights))


# --------------------------------------------------------------------------- layout
class _Layout:
    """Paints ground classes into the raster and keeps a mask of where objects may not stand."""

    def __init__(self, rng, taxonomy: Taxonomy, size, margin, res):
        self.rng, self.tax, self.size, self.res = rng, taxonomy, size, res
        n = int(round((size + 2 * margin) / res))
        self.raster = Raster(np.full((n, n), taxonomy.id_of("grass"), np.uint8), -margin, -margin, res)
        self.marks = np.zeros((n, n), np.uint8)
        self.blocked = np.zeros((n, n), np.uint8)  # no buildings/trees here (roads, water, ...)
        self.X, self.Y = self.raster.grid()

    def paint(self, mask, name, block=True):
        self.raster.data[mask] = self.tax.id_of(name)
        if block:
            self.blocked[mask] = 1

    def polygon_mask(self, corners_xy, pad=0):
        """The polygon's cells as (mask, row0, col0): a window of the raster around it, ``pad`` cells wider on
        each side (clipped to the raster). The same cells as filling the whole raster, at the window's cost."""
        col, row = self.raster.cell_coords(corners_xy[:, 0], corners_xy[:, 1])
        points = np.round(np.c_[col, row]).astype(np.int32)
        (c0, r0), (c1, r1) = points.min(axis=0) - pad, points.max(axis=0) + pad + 1
        r0, c0 = max(r0, 0), max(c0, 0)
        r1, c1 = max(min(r1, self.blocked.shape[0]), r0), max(min(c1, self.blocked.shape[1]), c0)
        mask = np.zeros((r1 - r0, c1 - c0), np.uint8)
        cv2.fillPoly(mask, [points - [c0, r0]], 1)
        return mask.astype(bool), r0, c0

    def clearance_cells(self, clearance_m):
        return max(1, int(clearance_m / self.res))

    def is_free(self, window, clearance_m=2.0):
        """Whether a polygon_mask ``window`` (padded by the clearance) grown by ``clearance_m`` touches nothing
        blocked: dilating within the padded window gives the same cells as dilating the whole raster."""
        mask, r0, c0 = window
        k = self.clearance_cells(clearance_m)
        grown = cv2.dilate(mask.astype(np.uint8), np.ones((2 * k + 1, 2 * k + 1), np.uint8))
        return not np.any(grown & self.blocked[r0 : r0 + mask.shape[0], c0 : c0 + mask.shape[1]])

    def block(self, window):
        mask, r0, c0 = window
        self.blocked[r0 : r0 + mask.shape[0], c0 : c0 + mask.shape[1]][mask] = 1

    def disk(self, cx, cy, r):
        return (self.X - cx) ** 2 + (self.Y - cy) ** 2 < r * r


def _rect_corners(cx, cy, length, width, yaw):
    c = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) * [length / 2, width / 2]
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    return c @ rot.T + [cx, cy]


def _paint_ground(lay: _Layout, rng) -> dict:
    s = lay.size
    X, Y = lay.X, lay.Y
    shape = X.shape
    lay.paint(smooth_noise(rng, shape, 18.0, lay.res) > 1.0, "dirt", block=False)
    lay.paint(smooth_noise(rng, shape, 10.0, lay.res) > 1.3, "vegetation", block=False)

    # Roads: one east-west road with a gentle bend, one straight north-south road; walkways beside.
    y_road = rng.uniform(0.3, 0.45) * s
    bend = rng.uniform(2.0, 5.0)
    d_ew = Y - (y_road + bend * np.sin(X / 35.0))
    x_road = rng.uniform(0.55, 0.75) * s
    d_ns = X - x_road
    half = 3.5
    for d in (d_ew, d_ns):
        lay.paint((np.abs(d) >= half) & (np.abs(d) < half + 2.0), "walkway")
    for d, along in ((d_ew, X), (d_ns, Y)):
        lay.paint(np.abs(d) < half, "road")
        centre_dash = (np.abs(d) < 0.08) & (np.mod(along, 6.0) < 3.0)
        edge_line = np.abs(np.abs(d) - (half - 0.3)) < 0.07
        lay.marks[(centre_dash | edge_line) & (np.abs(d) < half)] = 1

    # Parking lot north of the east-west road, with painted bays.
    px = rng.uniform(0.05, 0.25) * s
    py = y_road + bend + half + 3.0
    lot = (X >= px) & (X < px + 30) & (Y >= py) & (Y < py + 18)
    lay.paint(lot, "parking_lot")
    bay_lines = lot & (np.mod(X - px, 2.6) < 0.12) & ((Y < py + 5.5) | (Y > py + 12.5))
    lay.marks[bay_lines] = 1

    # Water: a pond with a ragged shore.
    wx, wy = rng.uniform(0.15, 0.35) * s, rng.uniform(0.7, 0.85) * s
    a, b = rng.uniform(10, 16), rng.uniform(7, 11)
    shore = ((X - wx) / a) ** 2 + ((Y - wy) / b) ** 2 + 0.12 * smooth_noise(rng, shape, 4.0, lay.res)
    lay.paint(shore < 1.0, "water")

    # Gravel yard and construction site in free space south-east.
    gx, gy = rng.uniform(0.05, 0.2) * s, rng.uniform(0.05, 0.15) * s
    lay.paint((X >= gx) & (X < gx + 20) & (Y >= gy) & (Y < gy + 14), "gravel")
    cx, cy = x_road + half + 4.0, rng.uniform(0.62, 0.72) * s
    site = (X >= cx) & (X < cx + 30) & (Y >= cy) & (Y < cy + 24)
    lay.paint(site, "construction")
    return dict(y_road=y_road, bend=bend, x_road=x_road, half=half, lot=(px, py), site=(cx, cy), pond=(wx, wy, a, b))


# --------------------------------------------------------------------------- objects
class _Objects:
    """Places the world's objects on the painted ground, in a fixed order (so a seed fixes them)."""

    def __init__(self, lay: _Layout, rng, ground: dict, height_at, tax: Taxonomy, mesh: MeshBuilder):
        self.lay, self.rng, self.ground, self.height_at, self.mesh = lay, rng, ground, height_at, mesh
        self.id = tax.id_of
        self.counts: dict[str, int] = {}

    def add(self, shape, name: str, colour, label: str | None = None):
        self.mesh.add(shape, self.id(name), colour)
        if label is not None:
            self.counts[label] = self.counts.get(label, 0) + 1

    def colour(self, name, spread=0.12):
        base = np.asarray(MATERIALS[name]["albedo"], np.float32)
        return np.clip(base * self.rng.uniform(1 - spread, 1 + spread, 3), 0, 255)

    def base_z(self, cx, cy, r):
        """Ground under a footprint of radius r, sunk slightly so no gap shows under walls."""
        xs, ys = cx + np.array([-r, r, 0, 0, 0]), cy + np.array([0, 0, -r, r, 0])
        return float(np.min(self.height_at(xs, ys))) - 0.2

    def place(self, length, width, clearance, tries=200):
        """A random free footprint (cx, cy, yaw) inside the flown area, marked taken; or None."""
        lo, hi = length, self.lay.size - length
        if hi <= lo:
            return None  # the world is too small for this footprint
        for _ in range(tries):
            cx, cy, yaw = self.rng.uniform(lo, hi), self.rng.uniform(lo, hi), self.rng.uniform(0, np.pi)
            window = self.lay.polygon_mask(
                _rect_corners(cx, cy, length, width, yaw), pad=self.lay.clearance_cells(clearance)
            )
            if self.lay.is_free(window, clearance):
                self.lay.block(window)
                return cx, cy, yaw
        return None

    def buildings(self, n=9):
        """Walls are 'building', roofs 'roof' (flat or gabled)."""
        rng = self.rng
        for _ in range(n):
            length, width = rng.uniform(10, 22), rng.uniform(8, 14)
            spot = self.place(length, width, clearance=3.0)
            if spot is None:
                continue
            cx, cy, yaw = spot
            z0, h = self.base_z(cx, cy, max(length, width) / 2), rng.uniform(4, 12)
            walls = self.colour("building")
            roof = self.colour("roof", 0.3) if rng.random() < 0.6 else self.colour("gravel")
            v, t = shapes.box((cx, cy), z0, (length, width, h), yaw)
            self.add((v, t[4:]), "building", walls, "building")  # box faces: bottom 0-1, top 2-3, walls 4-
            if rng.random() < 0.5:
                self.add((v, t[2:4]), "roof", roof)
            else:
                slopes, gables = shapes.gable_roof((cx, cy), z0 + h, length, width, rng.uniform(2, 4), yaw)
                self.add(slopes, "roof", roof)
                self.add(gables, "building", walls)

    def construction_site(self):
        """Material piles, a crane, containers (ground obstacles) and a truck."""
        rng, (sx, sy) = self.rng, self.ground["site"]
        for _ in range(3):
            px, py, r = sx + rng.uniform(4, 26), sy + rng.uniform(4, 20), rng.uniform(1.5, 3.0)
            pile = shapes.blob((px, py, self.base_z(px, py, r) + 0.2), (r, r * rng.uniform(0.8, 1.2), r * 0.6), rng)
            self.add(pile, "construction", self.colour("construction"), "construction pile")
        mx, my = sx + 24.0, sy + 19.0
        mz = self.base_z(mx, my, 1.0)
        self.add(shapes.box((mx, my), mz, (1.6, 1.6, 24.0)), "crane", self.colour("crane", 0.05), "crane")
        jib = rng.uniform(0, 2 * np.pi)
        jx, jy = mx + 9.0 * np.cos(jib), my + 9.0 * np.sin(jib)
        self.add(shapes.box((jx, jy), mz + 24.0, (30.0, 1.2, 1.4), jib), "crane", self.colour("crane", 0.05))
        for k in range(3):
            ox, oy = sx + 3.0 + 7.0 * k, sy + 2.5
            self.add(
                shapes.box((ox, oy), self.base_z(ox, oy, 3), (6.0, 2.4, 2.6)),
                "ground_obstacle",
                self.colour("ground_obstacle", 0.25),
                "ground_obstacle",
            )
        tx, ty = sx + 8.0, sy + 12.0
        self.add(
            shapes.box((tx, ty), self.base_z(tx, ty, 5), (10.0, 2.5, 3.4), rng.uniform(0, np.pi)),
            "truck",
            self.colour("truck"),
            "truck",
        )

    def car(self, x, y, heading):
        colour = self.rng.choice([[200, 200, 205], [30, 30, 35], [150, 20, 25], [40, 60, 120], [160, 160, 165]])
        colour = np.asarray(colour, np.float32) * self.rng.uniform(0.9, 1.1)
        z0 = self.base_z(x, y, 2)
        self.add(shapes.box((x, y), z0 + 0.2, (4.4, 1.8, 0.9), heading), "vehicle", colour, "vehicle")
        self.add(shapes.box((x, y), z0 + 1.1, (2.4, 1.6, 0.55), heading, top_scale=0.85), "vehicle", colour * 0.6)

    def traffic(self):
        """Cars in the parking bays and on the roads; trucks on the north-south road."""
        rng, g = self.rng, self.ground
        lx, ly = g["lot"]
        for i, bay in enumerate(rng.choice(11, size=7, replace=False)):
            self.car(lx + 1.3 + 2.6 * bay, ly + 2.7 if i % 2 == 0 else ly + 15.3, np.pi / 2)
        for k in range(4):
            x = rng.uniform(0.05, 0.95) * self.lay.size
            y = g["y_road"] + g["bend"] * np.sin(x / 35.0) + (1.7 if k % 2 else -1.7)
            self.car(x, y, np.arctan(g["bend"] / 35.0 * np.cos(x / 35.0)))
        for k in range(2):
            x, y = g["x_road"] + (1.8 if k else -1.8), rng.uniform(0.1, 0.9) * self.lay.size
            self.add(
                shapes.box((x, y), self.base_z(x, y, 5), (10.0, 2.5, 3.5), np.pi / 2),
                "truck",
                self.colour("truck"),
                "truck",
            )

    def power_line(self):
        """Cable towers on a line across the area, with three sagging cables between their tops."""
        tower_y = self.rng.uniform(0.85, 0.93) * self.lay.size
        tops = []
        for x in np.linspace(0.12, 0.88, 3) * self.lay.size:
            z0 = self.base_z(x, tower_y, 1.5)
            steel = self.colour("cable_tower", 0.05)
            self.add(
                shapes.box((x, tower_y), z0, (3.0, 3.0, 18.0), 0.0, top_scale=0.35), "cable_tower", steel, "cable_tower"
            )
            self.add(shapes.box((x, tower_y), z0 + 17.0, (0.6, 6.0, 0.5)), "cable_tower", steel)
            tops.append((x, z0 + 17.5))
            self.lay.blocked[self.lay.disk(x, tower_y, 3.0)] = 1
        s = np.linspace(0, 1, 13)
        for (xa, za), (xb, zb) in zip(tops[:-1], tops[1:]):
            for dy in (-2.5, 0.0, 2.5):
                pts = np.c_[xa + (xb - xa) * s, np.full_like(s, tower_y + dy), za + (zb - za) * s - 4.0 * s * (1 - s)]
                for p0, p1 in zip(pts[:-1], pts[1:]):
                    self.add(shapes.cylinder(p0, p1, 0.08, sides=6), "cable", self.colour("cable", 0.0))
                self.counts["cable"] = self.counts.get("cable", 0) + 1

    def blobs(self, n, radius, name, shape, lift=0.0, roughness=0.25, clearance=0.2, subdivisions=2):
        """Irregular objects (bushes, rocks) of radius in ``radius`` with (x, y, z) scales ``shape``."""
        for _ in range(n):
            r = self.rng.uniform(*radius)
            spot = self.place(2 * r, 2 * r, clearance=clearance, tries=30)
            if spot is not None:
                x, y, _ = spot
                self.add(
                    shapes.blob(
                        (x, y, self.base_z(x, y, r) + lift), np.multiply(r, shape), self.rng, roughness, subdivisions
                    ),
                    name,
                    self.colour(name),
                    name,
                )

    def trees(self, n=45):
        for _ in range(n):
            r = self.rng.uniform(2.0, 4.0)
            spot = self.place(2 * r, 2 * r, clearance=0.5, tries=50)
            if spot is None:
                continue
            x, y, _ = spot
            z0, trunk = self.base_z(x, y, 0.5), self.rng.uniform(1.5, 3.5)
            self.add(shapes.cylinder((x, y, z0), (x, y, z0 + trunk + r), 0.25), "tree", self.colour("tree") * 0.7)
            crown = shapes.blob((x, y, z0 + trunk + r * 0.8), (r, r, r * 0.85), self.rng, 0.25)
            self.add(crown, "tree", self.colour("tree"), "tree")

    def street_objects(self):
        """Barriers and bins (ground obstacles); people and bicycles on the walkways (rare classes)."""
        rng, g = self.rng, self.ground
        for _ in range(6):
            spot = self.place(2.0, 0.6, clearance=0.3, tries=40)
            if spot:
                x, y, yaw = spot
                self.add(
                    shapes.box((x, y), self.base_z(x, y, 1), (2.0, 0.6, 1.0), yaw),
                    "ground_obstacle",
                    self.colour("ground_obstacle", 0.3),
                    "ground_obstacle",
                )
        walk_y = g["y_road"] - g["half"] - 1.0
        for _ in range(6):
            x = rng.uniform(0.05, 0.95) * self.lay.size
            y = walk_y + g["bend"] * np.sin(x / 35.0)
            self.add(
                shapes.box((x, y), self.base_z(x, y, 0.3), (0.5, 0.35, 1.75), rng.uniform(0, np.pi)),
                "person",
                self.colour("person", 0.4),
                "person",
            )
        for _ in range(3):
            x, y = g["x_road"] + g["half"] + 1.0, rng.uniform(0.1, 0.9) * self.lay.size
            self.add(
                shapes.box((x, y), self.base_z(x, y, 1), (1.7, 0.2, 1.0), np.pi / 2 + rng.normal(0, 0.2)),
                "bicycle",
                self.colour("bicycle", 0.3),
                "bicycle",
            )

    def populate(self) -> dict:
        self.buildings()
        self.construction_site()
        self.traffic()
        self.power_line()
        self.trees()
        self.blobs(60, (0.6, 1.4), "vegetation", (1.0, 0.8, 0.6), lift=0.2, roughness=0.3)
        self.blobs(7, (0.5, 1.2), "rock", (1.0, 0.8, 0.55), roughness=0.35, subdivisions=1)
        self.street_objects()
        return self.counts


# --------------------------------------------------------------------------- terrain
def _terrain(rng, lay: _Layout, size, margin, cell=1.0, relief=1.5):
    n = int(round((size + 2 * margin) / cell)) + 1
    xs = -margin + np.arange(n) * cell
    X, Y = np.meshgrid(xs, xs)
    k = rng.uniform(0.5, 1.5, 4)
    phase = rng.uniform(0, 2 * np.pi, 4)
    z = 0.6 * np.sin(2 * np.pi * X / (120 * k[0]) + phase[0]) * np.cos(
        2 * np.pi * Y / (140 * k[1]) + phase[1]
    ) + 0.4 * np.sin(2 * np.pi * (X + Y) / (70 * k[2]) + phase[2])
    z = relief * (z + 0.25 * smooth_noise(rng, X.shape, 25.0, cell))
    # Flatten the pond to a water level just below its lowest shore.
    water = lay.raster.sample(X, Y) == lay.tax.id_of("water")
    if water.any():
        grown = cv2.dilate(water.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        z[grown] = z[grown & ~water].min() - 0.3  # the shore cells too, so the surface is flat to the bank
    heights = Raster(z.astype(np.float32), -margin - cell / 2, -margin - cell / 2, cell)
    ij = np.arange(n * n).reshape(n, n)
    a, b, c, d = ij[:-1, :-1].ravel(), ij[:-1, 1:].ravel(), ij[1:, 1:].ravel(), ij[1:, :-1].ravel()
    triangles = np.concatenate([np.c_[a, b, c], np.c_[a, c, d]]).astype(np.int32)
    vertices = np.c_[X.ravel(), Y.ravel(), z.ravel()]
    return heights, vertices, triangles


# --------------------------------------------------------------------------- entry point
def generate_world(
    seed: int,
    taxonomy: Taxonomy,
    size: float = 150.0,
    margin: float = 40.0,
    layout_res: float = 0.1,
    texture_res: float = 0.05,
) -> World:
    """Build the world for ``seed``; the same seed and parameters give the same world, bit for bit."""
    rng = np.random.default_rng(seed)
    lay = _Layout(rng, taxonomy, size, margin, layout_res)
    ground = _paint_ground(lay, rng)
    heights, tv, tt = _terrain(rng, lay, size, margin)
    mesh = MeshBuilder()
    height_at = lambda x, y: heights.sample(x, y, cv2.INTER_LINEAR)  # noqa: E731
    counts = _Objects(lay, rng, ground, height_at, taxonomy, mesh).populate()
    ov, ot, oc, oa = mesh.arrays()
    n_tex = int(round((size + 2 * margin) / texture_res))
    tex = fractal_noise(np.random.default_rng([seed, 1]), (n_tex, n_tex), texture_res)
    tex = np.clip(128 + 40 * tex, 0, 255).astype(np.uint8)
    return World(
        size,
        margin,
        seed,
        lay.raster,
        Raster(lay.marks, lay.raster.x0, lay.raster.y0, layout_res),
        heights,
        tv,
        tt,
        ov,
        ot,
        oc,
        oa,
        Raster(tex, -margin, -margin, texture_res),
        counts,
    )
