"""Tables 5 and 6 of runs that differ only in their seed: mean and spread (max - min) of each row, the
majority-class baseline beside them, and the two directions the paper's tables show, checked.

The directions (issue 20's targets for the CPU run): the RGB head, trained on pseudo labels, well above
the majority class (accuracy >= ``RGB_ACCURACY``); on thermal, the adapted regime above scratch by
more than the run-to-run spread of either.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from segfly.base.io import markdown_table, write_text
from segfly.firefly.pipeline import MAJORITY

RGB_ACCURACY = 0.85
FIGURES = ["accuracy", "fwmiou"]


def read_evaluations(folders: dict[int, str | Path]) -> dict[str, pd.DataFrame]:
    """``{"rgb", "thermal"}``: the evaluation tables of every seed's run, a ``seed`` column added."""
    tables = {}
    for name in ("rgb", "thermal"):
        parts = []
        for seed, folder in folders.items():
            path = Path(folder) / f"{name}.parquet"
            if not path.exists():
                raise FileNotFoundError(f"{path}: no {name} table; run evaluate_firefly for seed {seed} first")
            parts.append(pd.read_parquet(path).assign(seed=seed))
        tables[name] = pd.concat(parts, ignore_index=True)
    return tables


def over_seeds(table: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Per row ``keys``: mean and spread (max - min over seeds) of accuracy and FWmIoU, and the seeds."""
    grouped = table.groupby(keys, sort=False)[FIGURES]
    mean, spread = grouped.mean(), grouped.max() - grouped.min()
    out = mean.join(spread.add_suffix("_spread"))
    out["seeds"] = table.groupby(keys, sort=False).seed.nunique()
    return out.reset_index()[[*keys, "accuracy", "accuracy_spread", "fwmiou", "fwmiou_spread", "seeds"]]


def directions(rgb: pd.DataFrame, thermal: pd.DataFrame) -> pd.DataFrame:
    """The checks, each with its figures and whether it holds."""
    checks = []
    everything = rgb[rgb.evaluated_on == "SegFly-RGB"].set_index("train_labels")
    if "pseudo" in everything.index:
        head, base = everything.loc["pseudo"], everything.loc[MAJORITY]
        checks.append(
            {
                "check": f"RGB head (pseudo labels) accuracy >= {RGB_ACCURACY:.2f}",
                "figures": f"{head.accuracy:.4f} (spread {head.accuracy_spread:.4f}); majority class "
                f"{base.accuracy:.4f}",
                "holds": bool(head.accuracy >= RGB_ACCURACY),
            }
        )
    regimes = thermal.set_index("regime")
    if {"adapted", "scratch"} <= set(regimes.index):
        adapted, scratch = regimes.loc["adapted"], regimes.loc["scratch"]
        for figure in FIGURES:
            margin = adapted[figure] - scratch[figure]
            spread = max(adapted[f"{figure}_spread"], scratch[f"{figure}_spread"])
            checks.append(
                {
                    "check": f"thermal adapted - scratch {figure} > run-to-run spread",
                    "figures": f"{adapted[figure]:.4f} - {scratch[figure]:.4f} = {margin:+.4f}; spread "
                    f"{spread:.4f}; majority class {regimes.loc[MAJORITY, figure]:.4f}",
                    "holds": bool(margin > spread),
                }
            )
    return pd.DataFrame(checks)


def write_summary(folders: dict[int, str | Path], out: str | Path) -> dict[str, pd.DataFrame]:
    """``out`` (markdown): Table 5 and Table 6 over the seeds' runs, then the checks."""
    tables = read_evaluations(folders)
    rgb = over_seeds(tables["rgb"], ["train_labels", "evaluated_on"])
    thermal = over_seeds(tables["thermal"], ["regime"])
    checks = directions(rgb, thermal)
    seeds = ", ".join(str(s) for s in folders)
    text = (
        f"# Firefly over seeds {seeds}: mean and spread (max - min)\n\n"
        f"## Table 5: RGB, manual vs pseudo training labels\n\n{markdown_table(rgb, '{:.4f}')}\n\n"
        f"## Table 6: thermal regimes\n\n{markdown_table(thermal, '{:.4f}')}\n\n"
        f"## The paper's directions\n\n{markdown_table(checks)}\n"
    )
    write_text(out, text)
    return {"rgb": rgb, "thermal": thermal, "checks": checks}
