"""frames.parquet: its columns, poses and pairs, read back through Parquet."""

import numpy as np
import pandas as pd

from segfly.base.io import write_parquet
from segfly.inputs.manifest import COLUMNS, combine, scene_manifest, summary
from segfly.inputs.survey import pose_of


def test_manifest_rows_and_types(tiny_survey, taxonomy, tmp_path):
    frames = scene_manifest("tiny", tiny_survey, taxonomy, split="test")
    write_parquet(tmp_path / "frames.parquet", frames)
    back = pd.read_parquet(tmp_path / "frames.parquet")
    assert list(back.columns) == COLUMNS
    assert len(back) == len(pd.read_csv(tiny_survey / "poses.csv"))
    assert back.altitude_m.dtype == np.int32 and back.is_manual.dtype == bool
    row = back.iloc[5]
    np.testing.assert_allclose([row.cx_w, row.cy_w, row.cz_w], pose_of(row).center)
    assert (tiny_survey / row.image_path.split(str(tiny_survey) + "/")[1]).exists()
    thermal = back[back.modality == "thermal"].set_index("frame_id")
    rgb = back[back.modality == "rgb"].set_index("frame_id")
    assert set(thermal.pair_id) == set(rgb.index)


def test_combine_and_summary(tiny_survey, taxonomy):
    a = scene_manifest("a", tiny_survey, taxonomy, split="train")
    b = scene_manifest("b", tiny_survey, taxonomy, split="test")
    table = summary(combine([a, b]))
    assert list(table.columns) == ["scene", "split", "modality", "altitude_m", "frames", "manual"]
    assert table.frames.sum() == len(a) + len(b)
    assert set(table.split) == {"train", "test"}
