"""Per-pixel confidence of a rendered pseudo label (issue 16): how likely the pixel's class is right.

Each feature of a pixel's evidence (segfly.render.confidence.evidence) is cut into bins; a logistic model adds
one weight per bin (plus an intercept) and a monotone (isotonic, PAV) map turns the logistic score into a
calibrated confidence, so that pixels of confidence c are right about c of the time on the synthetic scenes it
was fitted on (config/confidence.yaml, refitted by ``snakemake confidence_fit``; :func:`fit_model`).

Stored as ``confidence/<frame_id>.png`` beside each label map: 8-bit, value v means confidence
v / 255; unlabeled pixels (class 0) are 0. A thermal frame's registration residual is one figure per
scene (the registration is one transform), so it cannot rank the pixels of a scene and is not used.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from segfly.base.jit import njit
from segfly.render.confidence.evidence import PIXEL_FEATURES, POINT_FEATURES, STAGES, PixelEvidence
from segfly.render.confidence.strata import STRATUM_BINS, block_strata

# Bin thresholds (value v falls in bin searchsorted(edges, v, side="right")); stage is categorical (0..4).
DEFAULT_EDGES = {
    "votes": [0.5, 1.5, 2.5, 3.5, 5.5, 8.5, 12.5, 20.5],
    "vote_margin": [0.01, 0.3, 0.5, 0.7, 0.9, 0.999],
    "knn_m": [1e-6, 0.1, 0.25, 0.5, 1.0, 2.0],
    "agreement": [0.51, 0.7, 0.8, 0.9, 0.999],
    "source_px": [0.5, 1.5, 2.5, 4.0, 6.0, 10.0, 16.0, 25.0],
    "edge_px": [1.5, 2.5, 3.5, 5.0, 7.0, 10.0, 15.0, 22.0],
    "depth_step_m": [0.05, 0.1, 0.2, 0.4, 0.8, 1.5, 3.0],
}
FEATURE_GROUPS = {
    "stage": ("stage",),
    "rendering": PIXEL_FEATURES,
    "lifting": POINT_FEATURES,
    "all": PIXEL_FEATURES + POINT_FEATURES,
}


class ConfidenceModelError(ValueError):
    """A confidence table that cannot be used (names the file and the problem)."""


# --- the model: binned logistic score, then an isotonic map ---


@dataclass
class ConfidenceModel:
    """Weights per bin of each feature used, an intercept, and the calibration (isotonic) knots."""

    features: dict  # name -> {"edges": [...] (none for stage), "weights": [...]}
    intercept: float
    calibration: dict  # {"score": [...], "confidence": [...]}: raw probability -> calibrated, monotone

    def term(self, name: str, values: np.ndarray) -> np.ndarray:
        """Each value's weight (float32); 0 for a feature the model does not use."""
        if name not in self.features:
            return np.zeros(np.shape(values), np.float32)
        f = self.features[name]
        weights = np.asarray(f["weights"], np.float32)
        if name == "stage":
            return weights[np.asarray(values, np.int64)]
        return weights[np.searchsorted(np.asarray(f["edges"], np.float64), values, side="right")]

    def point_terms(self, evidence: dict | None) -> np.ndarray | None:
        """Per point, the summed weight of its lifting features (one array per cloud, gathered per pixel);
        None for a cloud without them (a classified cloud): its pixels get the rendering terms only."""
        if not evidence or not all(name in evidence for name in POINT_FEATURES):
            return None
        weights = [_edges_and_weights(self, name) for name in POINT_FEATURES]
        return _point_terms(*(np.asarray(evidence[name]) for name in POINT_FEATURES), *(x for w in weights for x in w))

    def calibrate(self, probability: np.ndarray) -> np.ndarray:
        return np.interp(probability, self.calibration["score"], self.calibration["confidence"])

    def score_lut(self, size: int = 4096, span: float = 16.0):
        """Calibrated 8-bit confidence of logistic scores on a grid of ``size`` over [-span, span]."""
        grid = np.linspace(-span, span, size)
        lut = np.round(255 * self.calibrate(1 / (1 + np.exp(-grid)))).astype(np.uint8)
        return lut, -span, (size - 1) / (2 * span)

    def to_dict(self) -> dict:
        return {
            "intercept": float(self.intercept),
            "features": {
                n: {k: [float(x) if k == "edges" else round(float(x), 5) for x in v] for k, v in f.items()}
                for n, f in self.features.items()
            },  # edges exact
            "calibration": {k: [round(float(x), 6) for x in v] for k, v in self.calibration.items()},
        }

    @classmethod
    def from_dict(cls, d: dict, where: str = "confidence model") -> ConfidenceModel:
        try:
            features, intercept, calibration = d["features"], float(d["intercept"]), d["calibration"]
            for name, f in features.items():
                if name not in PIXEL_FEATURES + POINT_FEATURES:
                    raise ConfidenceModelError(
                        f"{where}: unknown feature {name!r} (known: {', '.join(PIXEL_FEATURES + POINT_FEATURES)})"
                    )
                bins = len(STAGES) if name == "stage" else len(f["edges"]) + 1
                if len(f["weights"]) != bins:
                    raise ConfidenceModelError(
                        f"{where}: feature {name} has {len(f['weights'])} weights for {bins} bins"
                    )
            x, y = np.asarray(calibration["score"], float), np.asarray(calibration["confidence"], float)
        except (KeyError, TypeError) as e:
            raise ConfidenceModelError(
                f"{where}: needs features (edges, weights), intercept and calibration "
                f"(score, confidence); {e!r} is missing or malformed"
            ) from None
        if (
            len(x) < 2
            or len(x) != len(y)
            or np.any(np.diff(x) < 0)
            or np.any(np.diff(y) < 0)
            or y.min() < 0
            or y.max() > 1
        ):
            raise ConfidenceModelError(
                f"{where}: calibration needs two or more non-decreasing score and "
                "confidence knots, confidence within 0..1"
            )
        return cls(features, intercept, {"score": list(x), "confidence": list(y)})


def load_models(path: str | Path) -> dict[str, ConfidenceModel]:
    """The confidence model of each modality from a table like config/confidence.yaml."""
    path = Path(path)
    try:
        table = yaml.safe_load(path.read_text())
    except OSError as e:
        raise ConfidenceModelError(f"{path}: cannot read the confidence table ({e.strerror})") from None
    except yaml.YAMLError as e:
        raise ConfidenceModelError(f"{path}: not valid YAML ({e})") from None
    if not isinstance(table, dict) or not table:
        raise ConfidenceModelError(f"{path}: expected a model per modality (rgb:, thermal:)")
    return {m: ConfidenceModel.from_dict(d, f"{path} ({m})") for m, d in table.items()}


@njit(cache=True, inline="always")
def _bin_weight(value, edges, weights):
    """The weight of ``value``'s bin: the number of edges at or below it, counted branch-free."""
    k = 0
    for m in range(edges.shape[0]):
        k += value >= edges[m]
    return weights[k]


@njit(cache=True)
def _point_terms(votes, margin, knn_m, agreement, e1, w1, e2, w2, e3, w3, e4, w4):
    """Per point, the float32 sum of its four lifting features' weights (in POINT_FEATURES order)."""
    out = np.empty(votes.shape[0], np.float32)
    w1, w2, w3, w4 = w1.astype(np.float32), w2.astype(np.float32), w3.astype(np.float32), w4.astype(np.float32)
    for k in range(votes.shape[0]):
        out[k] = (
            _bin_weight(votes[k], e1, w1) + _bin_weight(margin[k], e2, w2) + _bin_weight(knn_m[k], e3, w3)
        ) + _bin_weight(agreement[k], e4, w4)
    return out


@njit(cache=True)
def _block_terms(source_px, edge_px, depth_step, point, point_term, src_e, src_w, edge_e, edge_w, depth_e, depth_w):
    """Per block, the summed weights of its distance features and its point's lifting features."""
    bh, bw = source_px.shape
    out = np.zeros((bh, bw), np.float32)
    for i in range(bh):
        for j in range(bw):
            s = _bin_weight(source_px[i, j], src_e, src_w) + _bin_weight(edge_px[i, j], edge_e, edge_w)
            s += _bin_weight(depth_step[i, j], depth_e, depth_w)
            p = point[i, j]
            if p >= 0 and point_term.shape[0] > 0:
                s += point_term[p]
            out[i, j] = s
    return out


@njit(cache=True)
def _confidence_kernel(stage, block_terms, step, base, stage_w, lut, lut_lo, lut_scale, strata, bins, counts):
    """Each labelled pixel's confidence from its stage's weight and its block's terms; with ``counts`` (size 0:
    none) also its stratum counted: ``st * bins`` plus its block's offset in ``strata`` (strata.block_strata)."""
    h, w = stage.shape
    out = np.zeros((h, w), np.uint8)
    n = lut.shape[0]
    shift = 0 if step == 1 else 1  # blocks of 1 or 2 pixels
    tally = counts.shape[0] > 0
    for i in range(h):
        row = block_terms[i >> shift]
        row_strata = strata[i >> shift] if tally else strata[0]
        for j in range(w):
            st = stage[i, j]
            if st == 0:  # unlabeled
                continue
            s = base + stage_w[st] + row[j >> shift]
            k = int((s - lut_lo) * lut_scale + 0.5)
            out[i, j] = lut[min(max(k, 0), n - 1)]
            if tally:
                counts[st * bins + row_strata[j >> shift]] += 1
    return out


def _edges_and_weights(model: ConfidenceModel, name: str):
    f = model.features.get(name)
    if f is None:
        return np.zeros(0, np.float64), np.zeros(1, np.float64)
    return np.asarray(f["edges"], np.float64), np.asarray(f["weights"], np.float64)


def confidence_map(
    model: ConfidenceModel,
    e: PixelEvidence,
    point_term: np.ndarray | None,
    lut=None,
    strata: np.ndarray | None = None,
) -> np.ndarray:
    """8-bit confidence (v / 255) of each pixel of a rendered frame, from its evidence (0 where unlabeled, stage 0);
    ``point_term`` in the order ``e.point`` indexes.
    Given ``strata`` (int64, strata.STRATA long), each labelled pixel is also counted into its stratum
    in the same pass: the render rule's strata.parquet at no second pass over the frame."""
    lut, lo, scale = lut if lut is not None else model.score_lut()
    stage_w = (
        np.asarray(model.features["stage"]["weights"], np.float64)
        if "stage" in model.features
        else np.zeros(len(STAGES))
    )
    terms = point_term if point_term is not None else np.zeros(0, np.float32)
    blocks = _block_terms(
        e.source_px,
        e.edge_px,
        e.depth_step_m,
        e.point,
        terms,
        *_edges_and_weights(model, "source_px"),
        *_edges_and_weights(model, "edge_px"),
        *_edges_and_weights(model, "depth_step_m"),
    )
    if strata is None:
        offsets, counts = np.zeros((1, 1), np.int64), np.zeros(0, np.int64)
    else:
        offsets, counts = block_strata(e), strata
    return _confidence_kernel(
        e.stage, blocks, e.step, float(model.intercept), stage_w, lut, lo, scale, offsets, STRATUM_BINS, counts
    )


def encode(confidence: np.ndarray) -> np.ndarray:
    """Confidence in 0..1 as stored: uint8, v = round(255 c)."""
    c = np.asarray(confidence, np.float64)
    if np.any(~np.isfinite(c)) or c.min(initial=0) < 0 or c.max(initial=0) > 1:
        raise ValueError("confidence must lie within 0..1")
    return np.round(255 * c).astype(np.uint8)


def decode(stored: np.ndarray) -> np.ndarray:
    """A stored confidence map (uint8) as float32 in 0..1."""
    if stored.dtype != np.uint8:
        raise ValueError(f"confidence maps are 8-bit, got {stored.dtype}")
    return stored.astype(np.float32) / 255


# --- fitting ---


def pav(y: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Isotonic (non-decreasing) least-squares fit of ``y`` in the given order: pool adjacent violators."""
    y = np.asarray(y, np.float64)
    w = np.ones_like(y) if weights is None else np.asarray(weights, np.float64)
    means, sizes, counts = [], [], []
    for value, weight in zip(y, w):
        means.append(value)
        sizes.append(weight)
        counts.append(1)
        while len(means) > 1 and means[-2] > means[-1]:  # a violation: pool the last two blocks
            m, s, c = means.pop(), sizes.pop(), counts.pop()
            total = sizes[-1] + s
            means[-1] = (means[-1] * sizes[-1] + m * s) / total if total > 0 else 0.5 * (means[-1] + m)
            sizes[-1], counts[-1] = total, counts[-1] + c
    return np.repeat(means, counts)


def _design(table, names: tuple[str, ...], edges: dict):
    """One-hot columns of every feature's bins; returns the matrix and each feature's column slice."""
    columns, slices, start = [], {}, 0
    for name in names:
        values = np.asarray(table[name])
        if name == "stage":
            code, bins = values.astype(np.int64), len(STAGES)
        else:
            code, bins = np.searchsorted(edges[name], values, side="right"), len(edges[name]) + 1
        onehot = np.zeros((len(values), bins), np.float32)
        onehot[np.arange(len(values)), code] = 1
        columns.append(onehot)
        slices[name] = slice(start, start + bins)
        start += bins
    return np.hstack(columns + [np.ones((len(table), 1), np.float32)]), slices


def _logistic(x: np.ndarray, y: np.ndarray, l2: float = 1.0, iterations: int = 30) -> np.ndarray:
    """Weights of an L2-penalised logistic regression by Newton's method (intercept, last column, unpenalised)."""
    beta = np.zeros(x.shape[1])
    penalty = np.full(x.shape[1], l2)
    penalty[-1] = 0
    for _ in range(iterations):
        p = 1 / (1 + np.exp(-np.clip(x @ beta, -30, 30)))
        gradient = x.T @ (p - y) + penalty * beta
        hessian = (x * (p * (1 - p))[:, None]).T @ x + np.diag(penalty + 1e-9)
        step = np.linalg.solve(hessian, gradient)
        beta -= step
        if np.abs(step).max() < 1e-6:
            break
    return beta


def isotonic_knots(probability: np.ndarray, correct: np.ndarray, bins: int = 100) -> dict:
    """The calibration knots: PAV of correctness over ``bins`` quantile bins of the raw probability."""
    order = np.argsort(probability, kind="stable")
    groups = np.array_split(order, min(bins, len(order)))
    x = np.array([probability[g].mean() for g in groups])
    fitted = pav(np.array([correct[g].mean() for g in groups]), np.array([len(g) for g in groups], float))
    return {"score": [0.0, *x, 1.0], "confidence": [float(fitted[0]), *fitted, float(fitted[-1])]}


def fit_model(
    samples, names: tuple[str, ...] = FEATURE_GROUPS["all"], edges: dict = DEFAULT_EDGES, l2: float = 1.0
) -> ConfidenceModel:
    """The model on ``samples`` (a table of features and ``correct``, one row per sampled pixel)."""
    x, slices = _design(samples, names, {k: np.asarray(v) for k, v in edges.items()})
    y = np.asarray(samples["correct"], np.float64)
    beta = _logistic(x, y, l2)
    features = {
        n: ({"weights": list(beta[s])} if n == "stage" else {"edges": list(edges[n]), "weights": list(beta[s])})
        for n, s in slices.items()
    }
    model = ConfidenceModel(features, float(beta[-1]), {"score": [0.0, 1.0], "confidence": [0.0, 1.0]})
    model.calibration = isotonic_knots(raw_probability(model, samples), y)
    return model


def raw_probability(model: ConfidenceModel, samples) -> np.ndarray:
    """The logistic (uncalibrated) probability of sampled pixels."""
    score = model.intercept + sum(model.term(n, np.asarray(samples[n])) for n in model.features)
    return 1 / (1 + np.exp(-np.asarray(score, np.float64)))


def predict(model: ConfidenceModel, samples) -> np.ndarray:
    """Calibrated confidence of sampled pixels, quantised as stored (v / 255)."""
    return np.round(255 * model.calibrate(raw_probability(model, samples))) / 255


def modality_model(path: str | Path, modality: str) -> ConfidenceModel:
    """The model of ``modality`` in the confidence table at ``path``; a clear error where it has none."""
    models = load_models(path)
    if modality not in models:
        raise ConfidenceModelError(
            f"{path}: no confidence model for {modality} (it has {', '.join(models)}); "
            "refit it with `snakemake confidence_fit`"
        )
    return models[modality]
