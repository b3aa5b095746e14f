"""The stand-in for the person who labels the selected frames of a synthetic scene.

Copies the held-out truth labels of exactly the frames on the annotation list, so the demo runs
the loop a real user runs: select sources -> annotate -> lift.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from ..io import write_label
from . import truth


def annotate(survey: str | Path, annotation_list: pd.DataFrame, out_dir: str | Path) -> int:
    out_dir = Path(out_dir)
    for frame_id in annotation_list.frame_id:
        write_label(out_dir / f"{frame_id}.png", truth.read_label(Path(survey), frame_id))
    return len(annotation_list)
