"""Fault injection: a full disk, a label edited mid-job, a job killed, two runs at once.

After each fault the rerun finishes, no input (survey, manual labels) has changed and what was made
before the fault is intact. The unit-level tests inject the fault into the package functions; the
workflow-level ones (slow) copy the suite's one built one-scene project (conftest.tiny_oracle_build).
"""

import errno
import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import copy_build
from support.projects import ORACLE_TARGET, SNAKEMAKE, snakemake

from segfly.base.io import DiskFullError, InputChangedError, unchanged_during, write_image, write_label, write_text
from segfly.dataset.export import export_frames


def checksums(*folders: Path) -> dict[str, str]:
    """sha256 of every file under ``folders`` (links followed), by path."""
    return {
        str(p): hashlib.sha256(p.read_bytes()).hexdigest()
        for folder in folders
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def relative_checksums(folder: Path) -> dict[str, str]:
    return {str(Path(k).relative_to(folder)): h for k, h in checksums(folder).items()}


def leftovers(folder: Path) -> list[str]:
    """Temporary files or folders of an interrupted write."""
    return [str(p) for p in folder.rglob("*") if ".tmp-" in p.name or p.name.endswith(".partial")]


# ---- a full disk during an export


@pytest.fixture
def export_inputs(tmp_path, taxonomy):
    """Six frames' images, rendered labels and one manual label: the inputs of export_frames."""
    rng = np.random.default_rng(0)
    survey, rendered, manual_dir = tmp_path / "survey", tmp_path / "rendered" / "40m", tmp_path / "annotations"
    rows = []
    for i in range(6):
        frame = f"f{i}"
        write_image(survey / "images" / "rgb" / "40m" / f"{frame}.jpg", rng.integers(0, 255, (96, 128, 3), np.uint8))
        write_label(rendered / f"{frame}.png", rng.choice(taxonomy.ids, (96, 128)).astype(np.uint8))
        rows.append(
            {
                "frame_id": frame,
                "modality": "rgb",
                "altitude_m": 40,
                "image_path": str(survey / "images" / "rgb" / "40m" / f"{frame}.jpg"),
            }
        )
    write_label(manual_dir / "f0.png", rng.choice(taxonomy.ids, (96, 128)).astype(np.uint8))
    return pd.DataFrame(rows), {"f0": manual_dir / "f0.png"}, rendered.parent


def _export(export_inputs, taxonomy, out_dir):
    frames, manual, rendered = export_inputs
    return export_frames(frames, "rgb", manual, rendered, None, taxonomy, out_dir)


def _mount_tmpfs(folder: Path, size: int) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    if (
        subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], capture_output=True
        ).returncode
        != 0
    ):
        pytest.skip("mounting a small tmpfs needs root (CAP_SYS_ADMIN); the injected ENOSPC case still runs")


def _fill_disk(kind: str, disk: Path, needed: int, monkeypatch) -> callable:
    """Make writes under ``disk`` run out of space part-way; return what frees the space again."""
    if kind == "tmpfs":  # a real full file system: about half of what the export needs
        _mount_tmpfs(disk, needed // 2)
        return lambda: subprocess.run(["mount", "-o", f"remount,size={4 * needed}", str(disk)], check=True)
    real_replace, calls = os.replace, []

    def replace(src, dst):  # a rename that finds no room for the new entry, after a few that do
        calls.append(dst)
        if len(calls) > 4:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    return lambda: monkeypatch.setattr(os, "replace", real_replace)


@pytest.mark.parametrize("kind", ["injected", "tmpfs"])
def test_a_full_disk_fails_the_export_by_name_and_a_rerun_finishes(
    tmp_path, taxonomy, export_inputs, kind, monkeypatch
):
    reference = tmp_path / "reference"
    _export(export_inputs, taxonomy, reference / "RGB" / "scene")
    expected = relative_checksums(reference)
    inputs = checksums(tmp_path / "survey", tmp_path / "annotations", tmp_path / "rendered")
    disk = tmp_path / "disk"
    free = _fill_disk(kind, disk, sum(p.stat().st_size for p in reference.rglob("*") if p.is_file()), monkeypatch)
    try:
        out = disk / "RGB" / "scene"
        with pytest.raises(
            Exception,
            match=rf"{disk}/\S+: disk full \(No space left on device\).*nothing was "
            "written to it; free space and rerun",
        ) as failure:
            _export(export_inputs, taxonomy, out)
        assert isinstance(failure.value.__cause__ or failure.value, DiskFullError)
        assert leftovers(disk) == []  # no temporary file left behind
        written = relative_checksums(disk)
        assert written and all(expected[k] == h for k, h in written.items())  # what is there is complete
        free()
        _export(export_inputs, taxonomy, out)  # the rerun finishes: the same export
        assert relative_checksums(disk) == expected
        assert checksums(tmp_path / "survey", tmp_path / "annotations", tmp_path / "rendered") == inputs
    finally:
        if kind == "tmpfs":
            subprocess.run(["umount", str(disk)], check=True)


# ---- a writer killed mid-write


def test_a_write_killed_mid_way_keeps_the_old_target_and_the_next_write_clears_its_temporary(tmp_path):
    target = tmp_path / "metadata.csv"
    target.write_text("old,complete\n")
    killed = subprocess.run(
        [
            sys.executable,
            "-c",
            (
                "import os, signal, sys\nfrom segfly.base.io import atomic_output\n"
                "with atomic_output(sys.argv[1]) as tmp:\n"
                "    tmp.write_text('new,half')\n    os.kill(os.getpid(), signal.SIGKILL)\n"
            ),
            str(target),
        ]
    )
    assert killed.returncode == -signal.SIGKILL
    assert target.read_text() == "old,complete\n" and len(leftovers(tmp_path)) == 1
    write_text(target, "new,complete\n")
    assert target.read_text() == "new,complete\n" and leftovers(tmp_path) == []


# ---- a label edited while a job reads it


def _labels(tmp_path, n=3):
    paths = []
    for i in range(n):
        path = tmp_path / "annotations" / f"f{i}.png"
        write_label(path, np.full((8, 8), i, np.uint8))
        os.utime(path, ns=(1_700_000_000_000_000_000,) * 2)  # saved long before the job (not in this clock tick)
        paths.append(path)
    return paths


@pytest.mark.parametrize("edit", ["saved by an editor (new file renamed over it)", "rewritten in place", "deleted"])
def test_a_label_changed_while_a_job_reads_it_fails_the_job_naming_the_label(tmp_path, edit):
    paths = _labels(tmp_path)
    with pytest.raises(
        InputChangedError,
        match=rf"^{paths[1]}: changed while this job was reading it; nothing "
        "was written from it: rerun to use the new version$",
    ):
        with unchanged_during(paths):
            [p.read_bytes() for p in paths]
            if edit.startswith("saved"):
                write_label(paths[1], np.full((8, 8), 9, np.uint8))
            elif edit == "rewritten in place":
                paths[1].write_bytes(paths[2].read_bytes())  # the same file (inode), other content
            else:
                paths[1].unlink()


def test_labels_left_alone_pass_and_the_jobs_own_error_is_kept(tmp_path):
    paths = _labels(tmp_path)
    with unchanged_during(paths):
        [p.read_bytes() for p in paths]
    with pytest.raises(ValueError, match="the job's own error"):
        with unchanged_during(paths):
            raise ValueError("the job's own error")
    with pytest.raises(InputChangedError, match=rf"^{paths[0]} \(and 1 more\): changed") as failure:
        with unchanged_during(paths):
            paths[0].unlink()
            paths[2].unlink()
            raise ValueError("cannot read")  # a read that failed because the file changed
    assert isinstance(failure.value.__context__, ValueError)


def test_a_real_scenes_label_edited_while_it_is_accepted_fails_naming_it_and_a_rerun_takes_it(
    tmp_path, taxonomy, monkeypatch
):
    import segfly.labels.labelling as labelling

    frames = pd.DataFrame({"frame_id": ["a", "b"], "modality": "rgb", "altitude_m": 40, "width": 8, "height": 6})
    given = tmp_path / "labels"
    for frame, class_id in (("a", 6), ("b", 1)):
        write_label(given / f"{frame}.png", np.full((6, 8), class_id, np.uint8))
        os.utime(given / f"{frame}.png", ns=(1_700_000_000_000_000_000,) * 2)
    read, edited = labelling.read_label_file, []

    def read_while_a_person_saves_a(path, *args):  # a was read already: the job holds its old version
        if path.name == "b.png" and not edited:
            edited.append(write_label(given / "a.png", np.full((6, 8), 16, np.uint8)))  # a: 6 -> building
        return read(path, *args)

    monkeypatch.setattr(labelling, "read_label_file", read_while_a_person_saves_a)

    def accept():
        return labelling.accept_labels(
            "field", frames, frames[["frame_id"]], given, taxonomy, tmp_path / "manual", "list.csv", "pack"
        )

    with pytest.raises(InputChangedError, match=rf"^{given / 'a.png'}: changed while this job was reading it"):
        accept()
    assert not (tmp_path / "manual").exists()  # nothing written from the labels it read
    table = accept()  # the rerun reads the new version
    assert list(table.frame_id) == ["a", "b"]
    assert (labelling.read_image(tmp_path / "manual" / "a.png", grayscale=True) == 16).all()


# ---- the workflow: a job killed, two runs at once (one built project, copied per test)

TARGET = ORACLE_TARGET  # what tiny_oracle_build built: its dataset statistics


def _inputs(root: Path) -> dict[str, str]:
    return checksums(root / "resources" / "surveys", root / "resources" / "annotations")


def _results(root: Path) -> dict[str, str]:
    return checksums(root / "results")


def _start(root: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        SNAKEMAKE + ["--directory", str(root), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _wait_for(ready, run: subprocess.Popen, timeout_s: float = 120.0) -> None:
    deadline = time.time() + timeout_s
    while not ready() and run.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    assert run.poll() is None and ready(), "the run ended before the point the fault was to happen at"


@pytest.mark.slow
def test_a_job_killed_during_dataset_statistics_reruns_and_loses_nothing(tiny_oracle_build, tmp_path):
    root = copy_build(tiny_oracle_build, tmp_path / "killed")
    inputs, before = _inputs(root), _results(root)
    log = root / "logs" / "export" / "statistics.log"
    log.unlink()
    run = _start(root, "-j1", "--forcerun", "dataset_statistics", "--", TARGET)
    _wait_for(log.exists, run)  # the job has started
    os.killpg(run.pid, signal.SIGKILL)  # kill -9: Snakemake and the job, as a power loss would
    run.wait()
    kept = {k: h for k, h in _results(root).items() if ".tmp-" not in Path(k).name}
    assert {k: before.get(k) for k in kept} == kept  # no half-written file: each is whole (or absent)
    locked = snakemake(root, "-j1", TARGET)
    assert locked.returncode != 0 and "Directory cannot be locked" in locked.stderr, locked.stderr[-2000:]
    assert snakemake(root, "--unlock").returncode == 0
    assert any((root / ".snakemake" / "incomplete").iterdir())  # killed mid-job: Snakemake marked it incomplete
    rerun = snakemake(root, "-j1", TARGET, "--rerun-incomplete")
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    assert _inputs(root) == inputs and _results(root) == before  # the statistics too: the same again
    assert leftovers(root / "results") == []


@pytest.mark.slow
def test_a_second_snakemake_on_the_same_project_is_refused_and_the_first_finishes(tiny_oracle_build, tmp_path):
    root = copy_build(tiny_oracle_build, tmp_path / "twice")
    inputs, before = _inputs(root), _results(root)
    command = ("-j1", "--forcerun", "render_labels", "--", TARGET)  # one scene's labels, export, statistics
    first = _start(root, *command)
    locks = root / ".snakemake" / "locks"
    _wait_for(lambda: locks.exists() and any(locks.iterdir()), first)
    os.killpg(first.pid, signal.SIGSTOP)  # hold the first run (and its lock) while the second starts: no race
    try:
        second = snakemake(root, *command)  # the same command again, typed in another terminal
    finally:
        os.killpg(first.pid, signal.SIGCONT)
    assert second.returncode != 0
    assert "Directory cannot be locked" in second.stderr and "--unlock" in second.stderr, second.stderr[-2000:]
    stdout, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr[-3000:]
    assert "Nothing to be done" in snakemake(root, "-n", TARGET).stdout  # the rerun has nothing left to do
    assert _inputs(root) == inputs and _results(root) == before  # rendered and exported again, the same
