"""The taxonomy as data: OccuFly ids and colours, and the SegFly 15-class mapping."""

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

from segfly.base.taxonomy import Taxonomy, TaxonomyError

SEGFLY_IDS = [1, 2, 3, 4, 6, 7, 8, 9, 13, 14, 16, 17, 33, 34, 36]


def test_occufly_ids_names_and_colours(taxonomy):
    assert len(taxonomy.classes) == 22  # 21 classes + unlabeled
    assert taxonomy.unlabeled_id == 0
    assert list(taxonomy.ids) == [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14, 16, 17, 21, 22, 33, 34, 35, 36]
    assert taxonomy.id_of("road") == 1 and tuple(taxonomy.color_lut[1]) == (128, 0, 128)
    assert taxonomy.id_of("cable_tower") == 22 and tuple(taxonomy.color_lut[22]) == (106, 0, 255)
    assert taxonomy.name_of(36) == "truck" and tuple(taxonomy.color_lut[36]) == (128, 128, 64)


def test_segfly_mapping(taxonomy):
    assert [c.id for c in taxonomy.segfly_classes] == SEGFLY_IDS
    assert taxonomy.segfly_ids == SEGFLY_IDS
    labels = np.array([[5, 22, 11, 12], [21, 35, 1, 36]], np.uint8)
    np.testing.assert_array_equal(taxonomy.to_segfly(labels), [[9, 9, 0, 0], [0, 0, 1, 36]])
    for i in SEGFLY_IDS:
        assert taxonomy.segfly_lut[i] == i
    every = np.arange(256, dtype=np.uint8)  # label maps (uint8) go through OpenCV's lookup, other arrays index
    for ids in (every, every.reshape(16, 16)[:, ::2], every.astype(np.int64), every[:0]):
        np.testing.assert_array_equal(taxonomy.to_segfly(ids), taxonomy.segfly_lut[ids])


def test_invalid_ids_are_reported(taxonomy):
    labels = np.array([[0, 1, 10], [15, 36, 200]], np.uint8)
    assert taxonomy.invalid_ids(labels) == [10, 15, 200]
    assert taxonomy.invalid_ids(np.zeros((3, 3), np.uint8)) == []


def test_colorize(taxonomy):
    rgb = taxonomy.colorize(np.array([[0, 14], [16, 6]], np.uint8))
    assert rgb.shape == (2, 2, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb[0, 1], [0, 0, 255])
    np.testing.assert_array_equal(rgb[1, 0], [255, 0, 0])


def test_colorize_by_opencvs_lookup_equals_the_table(taxonomy):
    every_id = np.arange(256, dtype=np.uint8).reshape(16, 16)
    for labels in (every_id, np.tile(every_id, (3, 6))[:, ::3], every_id[:1, :5], every_id.astype(np.int64)):
        np.testing.assert_array_equal(taxonomy.colorize(labels), taxonomy.color_lut[labels])
    assert taxonomy.colorize(np.zeros((0, 4), np.uint8)).shape == (0, 4, 3)


def _write(tmp_path, text):
    path = tmp_path / "taxonomy.yaml"
    path.write_text(text)
    return path


def test_duplicate_ids_are_rejected_naming_the_file(tmp_path):
    path = _write(
        tmp_path, "classes:\n  - {id: 0, name: unlabeled, color: [0,0,0]}\n  - {id: 0, name: road, color: [1,2,3]}\n"
    )
    with pytest.raises(TaxonomyError, match=f"{path}.*unique"):
        Taxonomy.load(path)


def test_unknown_merge_target_is_rejected(tmp_path):
    path = _write(
        tmp_path,
        "classes:\n  - {id: 0, name: unlabeled, color: [0,0,0]}\n"
        "  - {id: 5, name: rock, color: [1,2,3]}\nsegfly:\n  merge: {rock: boulder}\n",
    )
    with pytest.raises(TaxonomyError, match="unknown class name 'boulder'"):
        Taxonomy.load(path)


def test_bad_colour_is_rejected(tmp_path):
    path = _write(tmp_path, "classes:\n  - {id: 0, name: unlabeled, color: [0,0,300]}\n")
    with pytest.raises(TaxonomyError, match="color"):
        Taxonomy.load(path)


@pytest.mark.parametrize(
    "entry, message",
    [("boulder: 1.0", "unknown class name 'boulder'"), ("rock: lots", "cannot read taxonomy: could not convert")],
)
def test_a_bad_occufly_frequency_is_rejected_naming_the_file(tmp_path, entry, message):
    path = _write(
        tmp_path,
        "classes:\n  - {id: 0, name: unlabeled, color: [0,0,0]}\n"
        f"  - {{id: 5, name: rock, color: [1,2,3]}}\noccufly_frequency_pct:\n  {entry}\n",
    )
    with pytest.raises(TaxonomyError, match=f"{path}: {message}"):
        Taxonomy.load(path)


# The SegFly paper's source: ../shared beside the checkout, else the workplace's copy (a clone elsewhere).
_PAPERS = [REPO.parent / "shared" / "paper" / "segfly-paper.tex", Path("/work/shared/paper/segfly-paper.tex")]
PAPER = next((p for p in _PAPERS if p.is_file()), _PAPERS[0])


@pytest.mark.skipif(not PAPER.is_file(), reason="the paper's LaTeX source is not beside the checkout")
def test_the_occufly_frequencies_are_the_papers_macros(taxonomy):
    """Every stored frequency equals the paper's \\<class>@occuflyfreq (its names lack our underscores and some
    are plural); flying animals alone has no class here."""
    macros = dict(re.findall(r"\\newcommand\{\\(\w+)@occuflyfreq\}\{([\d.]+)\}", PAPER.read_text()))
    ours = {taxonomy.name_of(i).replace("_", ""): v for i, v in taxonomy.occufly_frequency.items()}
    paper = {name: float(value) for name, value in macros.items()}
    for name, value in ours.items():
        assert paper.get(name, paper.get(name + "s")) == value, name
    assert len(ours) == len(paper) - 1 == 21 and "flyinganimals" in paper
