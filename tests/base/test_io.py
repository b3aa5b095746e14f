"""Atomic writes and tables."""

import numpy as np
import pandas as pd
import pytest
from conftest import folder_state

from segfly.base.io import (
    atomic_output,
    markdown_table,
    read_image,
    write_image,
    write_label,
    write_table,
)


def test_atomic_output_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError):
        with atomic_output(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def test_atomic_output_replaces_whole(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with atomic_output(target) as tmp:
        tmp.write_text("new")
        assert target.read_text() == "old"  # untouched until complete
    assert target.read_text() == "new" and len(list(tmp_path.iterdir())) == 1


def test_outputs_get_the_umask_mode_not_mkstemps_0600(tmp_path):
    import os
    import stat

    write_table(tmp_path / "t", pd.DataFrame({"a": [1]}))
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE((tmp_path / "t.md").stat().st_mode) == 0o666 & ~mask


def test_images_round_trip_in_rgb_order(tmp_path):
    image = np.zeros((4, 5, 3), np.uint8)
    image[..., 0] = 200  # red
    write_image(tmp_path / "a.png", image)
    np.testing.assert_array_equal(read_image(tmp_path / "a.png"), image)
    labels = np.arange(20, dtype=np.uint8).reshape(4, 5)
    write_label(tmp_path / "l.png", labels)
    np.testing.assert_array_equal(read_image(tmp_path / "l.png", grayscale=True), labels)
    with pytest.raises(ValueError, match="uint8"):
        write_label(tmp_path / "bad.png", labels.astype(np.int32))


def test_read_image_names_the_file(tmp_path):
    path = tmp_path / "broken.jpg"
    path.write_bytes(b"\x00\x01")
    with pytest.raises(OSError, match="broken.jpg"):
        read_image(path)


def test_tables_in_parquet_and_markdown(tmp_path):
    frame = pd.DataFrame({"scene": ["a", "b"], "accuracy": [0.91234, 0.5]})
    write_table(tmp_path / "t", frame)
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "t.parquet"), frame)
    assert (tmp_path / "t.md").read_text() == "| scene | accuracy |\n|---|---|\n| a | 0.912 |\n| b | 0.500 |\n"
    assert markdown_table(frame.iloc[:0]).startswith("| scene | accuracy |")


def test_an_optional_table_is_written_or_an_earlier_ones_removed(tmp_path):
    from segfly.base.io import write_optional_table

    frame = pd.DataFrame({"scene": ["a"], "accuracy": [0.9]})
    write_optional_table(tmp_path / "t", frame)
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "t.parquet"), frame)
    (tmp_path / "u.md").write_text("kept")
    write_optional_table(tmp_path / "t", None)  # this run has none: the earlier run's goes, nothing else
    assert sorted(p.name for p in tmp_path.iterdir()) == ["u.md"]
    write_optional_table(tmp_path / "t", None)  # and none there is no error


def test_html_tables_page_heads_each_table_and_skips_empty_ones(tmp_path):
    from segfly.base.io import write_html_tables

    page = tmp_path / "tables.html"
    write_html_tables(
        page,
        "scene <1>",
        {"ablation": pd.DataFrame({"setting": ["D"], "accuracy": [0.98765]}), "empty": pd.DataFrame()},
    )
    text = page.read_text()
    assert "<h1>scene &lt;1&gt;</h1>" in text and "<h2>ablation</h2>" in text and "0.988" in text
    assert "empty" not in text


@pytest.mark.parametrize("symbolic", [False, True])
def test_link_refuses_to_write_onto_its_own_source(tmp_path, symbolic):
    from segfly.base.io import SourceOverwriteError, link

    photos = tmp_path / "photos"
    photos.mkdir()
    (photos / "a.jpg").write_bytes(b"\xff\xd8 a photo \xff\xd9")
    (photos / "alias.jpg").symlink_to(photos / "a.jpg")  # a symlinked input, resolving to a.jpg
    (tmp_path / "via").symlink_to(photos, target_is_directory=True)
    before = folder_state(tmp_path)
    for source, target in [
        (photos / "a.jpg", photos / "a.jpg"),  # the same path
        (photos / "a.jpg", tmp_path / "via" / "a.jpg"),  # the same entry via a symlinked folder
        (photos / "alias.jpg", photos / "a.jpg"),  # the file a symlinked source resolves to
        (photos / "alias.jpg", photos / "alias.jpg"),
    ]:  # the user's symlink itself
        with pytest.raises(SourceOverwriteError, match=rf"^{target}: is the input file {source} itself.*refused"):
            link(source, target, symbolic=symbolic)
    assert folder_state(tmp_path) == before  # nothing written, not even a temporary


def test_link_leaves_a_target_that_already_links_the_same_file(tmp_path):
    import os

    from segfly.base.io import link

    source = tmp_path / "a.jpg"
    source.write_bytes(b"photo")
    os.link(source, tmp_path / "hard.jpg")  # the same inode, another entry
    (tmp_path / "soft.jpg").symlink_to(source)
    before = folder_state(tmp_path)
    link(source, tmp_path / "hard.jpg")
    link(source, tmp_path / "soft.jpg", symbolic=True)
    assert folder_state(tmp_path) == before and (tmp_path / "hard.jpg").stat().st_ino == source.stat().st_ino
    link(source, tmp_path / "new.jpg")
    assert (tmp_path / "new.jpg").stat().st_ino == source.stat().st_ino and source.read_bytes() == b"photo"


def test_atomic_folder_replaces_whole_and_keeps_the_old_until_complete(tmp_path):
    from segfly.base.io import atomic_folder

    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(OSError, match="disk full"):
        with atomic_folder(out) as tmp:
            (tmp / "half.txt").write_text("half")
            raise OSError("disk full")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"] and (out / "old.txt").read_text() == "old"
    with atomic_folder(out) as tmp:
        (tmp / "new.txt").write_text("new")
        assert (out / "old.txt").exists() and not (out / "new.txt").exists()
    assert sorted(p.name for p in out.iterdir()) == ["new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_atomic_folder_puts_back_a_folder_a_killed_swap_left_aside(tmp_path):
    from segfly.base.io import atomic_folder

    out = tmp_path / "out"
    aside = tmp_path / ".out.replaced"  # killed between the swap's two renames
    aside.mkdir()
    (aside / "survey.yaml").write_text("old")
    stale = tmp_path / ".out.tmp-folder-x1"  # a killed run's half-built folder
    stale.mkdir()
    (stale / "half").write_text("")
    with pytest.raises(RuntimeError):
        with atomic_folder(out):
            assert (out / "survey.yaml").read_text() == "old" and not stale.exists()
            raise RuntimeError("stop before the swap")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"] and (out / "survey.yaml").read_text() == "old"
