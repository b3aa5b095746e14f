"""The class taxonomy, loaded from ``config/taxonomy.yaml`` (ids, names, colours, the SegFly remap, OccuFly's
class frequencies).

Label maps are uint8 arrays of class ids; every lookup here is a 256-entry table, so remapping
and colouring a label map cost one gather per pixel.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml


class TaxonomyError(ValueError):
    pass


@dataclass(frozen=True)
class SemanticClass:
    id: int
    name: str
    color: tuple[int, int, int]


class Taxonomy:
    def __init__(
        self,
        classes: list[SemanticClass],
        unlabeled: str,
        merge: dict[str, str],
        ignore: list[str],
        source: str = "<taxonomy>",
        occufly_frequency_pct: dict[str, float] | None = None,
    ):
        self.source = source
        self.classes = sorted(classes, key=lambda c: c.id)
        self._by_name = {c.name: c for c in self.classes}
        self._by_id = {c.id: c for c in self.classes}
        if len(self._by_name) != len(self.classes) or len(self._by_id) != len(self.classes):
            raise TaxonomyError(f"{source}: class ids and names must be unique")
        self.unlabeled_id = self.id_of(unlabeled)
        # OccuFly's share of points per class id (%), the lifting's default tie-break prior
        self.occufly_frequency = {self.id_of(n): float(v) for n, v in (occufly_frequency_pct or {}).items()}

        self.valid_lut = np.zeros(256, dtype=bool)
        self.color_lut = np.zeros((256, 3), dtype=np.uint8)
        for c in self.classes:
            self.valid_lut[c.id] = True
            self.color_lut[c.id] = c.color

        # SegFly remap: identity on valid ids, then merges, then ignored classes to unlabeled.
        self.segfly_lut = np.full(256, self.unlabeled_id, dtype=np.uint8)
        for c in self.classes:
            self.segfly_lut[c.id] = c.id
        for src, dst in merge.items():
            if dst in merge or dst in ignore:
                raise TaxonomyError(f"{source}: merge target {dst!r} is itself remapped")
            self.segfly_lut[self.id_of(src)] = self.id_of(dst)
        for name in ignore:
            self.segfly_lut[self.id_of(name)] = self.unlabeled_id
        kept = sorted({int(self.segfly_lut[c.id]) for c in self.classes} - {self.unlabeled_id})
        self.segfly_classes = [self._by_id[i] for i in kept]

    @classmethod
    def load(cls, path: str | Path) -> Taxonomy:
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text())
            classes = [
                SemanticClass(int(c["id"]), str(c["name"]), tuple(int(v) for v in c["color"])) for c in data["classes"]
            ]
            segfly = data.get("segfly", {})
            frequency = {str(n): float(v) for n, v in (data.get("occufly_frequency_pct") or {}).items()}
        except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as err:
            raise TaxonomyError(f"{path}: cannot read taxonomy: {err}") from err
        for c in classes:
            if not 0 <= c.id <= 255 or len(c.color) != 3 or not all(0 <= v <= 255 for v in c.color):
                raise TaxonomyError(f"{path}: class {c.name!r}: id must be 0..255 and color three 0..255 values")
        return cls(
            classes,
            data.get("unlabeled", "unlabeled"),
            dict(segfly.get("merge", {})),
            list(segfly.get("ignore", [])),
            source=str(path),
            occufly_frequency_pct=frequency,
        )

    # ---- lookups
    def id_of(self, name: str) -> int:
        try:
            return self._by_name[name].id
        except KeyError:
            raise TaxonomyError(f"{self.source}: unknown class name {name!r}") from None

    def name_of(self, class_id: int) -> str:
        return self._by_id[int(class_id)].name

    @property
    def ids(self) -> np.ndarray:
        return np.array([c.id for c in self.classes], dtype=np.uint8)

    @property
    def segfly_ids(self) -> list[int]:
        """The ids of the SegFly classes (what to_segfly maps onto, unlabeled aside), ascending: the rows and
        columns of every score table."""
        return [c.id for c in self.segfly_classes]

    # ---- label maps
    def invalid_ids(self, labels: np.ndarray) -> list[int]:
        """Ids present in ``labels`` that the taxonomy does not define."""
        present = np.flatnonzero(np.bincount(np.asarray(labels, dtype=np.uint8).ravel(), minlength=256))
        return [int(i) for i in present if not self.valid_lut[i]]

    def to_segfly(self, labels: np.ndarray) -> np.ndarray:
        """Apply the SegFly 15-class mapping (merges, ignored classes -> unlabeled)."""
        labels = np.asarray(labels)
        if labels.dtype == np.uint8 and labels.ndim <= 2 and labels.size:  # a label map: OpenCV's table lookup
            # faster than indexing (docs/decisions/0005-array-steps.md)
            return cv2.LUT(labels, self.segfly_lut).reshape(labels.shape)
        return self.segfly_lut[labels]

    def colorize(self, labels: np.ndarray) -> np.ndarray:
        """(H, W) ids -> (H, W, 3) RGB colour preview."""
        labels = np.asarray(labels)
        if labels.dtype == np.uint8 and labels.ndim == 2 and labels.size:  # OpenCV's lookup per channel
            grey = cv2.cvtColor(np.ascontiguousarray(labels), cv2.COLOR_GRAY2RGB)
            # faster than indexing (docs/decisions/0005-array-steps.md)
            return cv2.LUT(grey, self.color_lut.reshape(1, 256, 3))
        return self.color_lut[labels]
