"""Bench figures as data (segfly.bench.records): one JSON line per run with its machine, commit and date, the
performance page written from each bench's latest record, and the handbook's page in step with the history."""

import json
from datetime import datetime, timezone

import pytest

from segfly.bench import records
from segfly.bench.run import main as bench_main


def _figures(seconds):
    return {
        "points": 5,
        "random": {"render_s": seconds, "cpu_s": {"four_stages": seconds}},
        "coherent": {"render_s": seconds / 2, "cpu_s": {"four_stages": seconds / 2}},
    }


def test_a_record_names_its_bench_machine_commit_and_date():
    entry = records.record("render", {"s": 1.5}, datetime(2026, 12, 25, 9, 30, tzinfo=timezone.utc))
    assert entry["bench"] == "render" and entry["figures"] == {"s": 1.5}
    assert entry["date"] == "2026-12-25T09:30:00+00:00"
    assert entry["commit"] != "" and entry["machine"]["cpus"] >= 1 and entry["machine"]["python"].count(".") == 2


def test_runs_append_one_line_each_and_read_back_oldest_first(tmp_path):
    newer = records.record("render", _figures(0.2), datetime(2026, 12, 25, tzinfo=timezone.utc))
    older = records.record("render", _figures(0.4), datetime(2026, 12, 1, tzinfo=timezone.utc))
    records.append(newer, tmp_path)
    path = records.append(older, tmp_path)
    assert path == tmp_path / "render.jsonl" and len(path.read_text().splitlines()) == 2
    history = records.read_history(tmp_path)
    assert [r["figures"]["random"]["render_s"] for r in history["render"]] == [0.4, 0.2]


def test_a_damaged_history_names_the_file_and_line(tmp_path):
    (tmp_path / "dag.jsonl").write_text(json.dumps(records.record("dag", {"s": 1})) + "\n{cut\n")
    with pytest.raises(ValueError, match=r"dag\.jsonl:2: not a JSON record"):
        records.read_history(tmp_path)


def test_the_page_shows_each_benchs_latest_record_with_groups_side_by_side(tmp_path):
    for day, seconds in ((1, 0.4), (20, 0.2)):
        entry = records.record("render", _figures(seconds), datetime(2026, 12, day, tzinfo=timezone.utc))
        entry["commit"], entry["machine"] = f"c{day}", {**entry["machine"], "cpu": "Test CPU", "cpus": 2}
        records.append(entry, tmp_path)
    page = records.performance_page(tmp_path)
    assert "## render" in page and "Measured 2026-12-20 at commit `c20` on Test CPU, 2 logical CPUs" in page
    assert "(2 records in the history)" in page
    assert "| figure | random | coherent |" in page
    assert "| render_s | 0.2 | 0.1 |" in page and "| cpu_s.four_stages | 0.2 | 0.1 |" in page
    assert "| points | 5 |" in page and "0.4" not in page  # the older run is history only


def test_an_empty_history_says_so(tmp_path):
    assert "No bench has been recorded yet." in records.performance_page(tmp_path)


def test_a_bench_run_records_itself_unless_told_not_to(tmp_path, capsys):
    bench_main(["camera", "--repeats", "1", "--history", str(tmp_path), "--no-record"])
    assert not list(tmp_path.iterdir())
    bench_main(["camera", "--repeats", "1", "--history", str(tmp_path)])
    (entry,) = records.read_history(tmp_path)["camera"]
    assert set(entry["figures"]) == {
        "project_100000_points",
        "project_1000000_points",
        "project_4000000_points",
        "undistort",
    }
    assert entry["figures"]["undistort"]["pixels"] == 1000 * 750
    assert f"recorded in {tmp_path / 'camera.jsonl'}" in capsys.readouterr().out


def test_the_handbooks_performance_page_is_written_from_the_history():
    assert records.PAGE.read_text() == records.performance_page(records.HISTORY), "run `make perf-docs`"
