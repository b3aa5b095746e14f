"""A failing job's log (segfly.base.logs.logging_to): the error line first, then its traceback, with the warnings."""

import warnings

import pytest

from segfly.base.logs import FrameError, logging_to, naming_frame


def _fail_rendering(frame_id: str) -> None:
    with naming_frame(frame_id, "render"):
        warnings.warn("depth buffer saturated", RuntimeWarning, stacklevel=1)
        raise ValueError("bad pixels")


def test_a_failing_frame_logs_its_line_then_the_traceback_with_the_warning_before(tmp_path, capsys):
    log = tmp_path / "logs" / "render.log"
    with warnings.catch_warnings(), pytest.raises(FrameError), logging_to(log):
        warnings.simplefilter("always")
        _fail_rendering("f7")
    text = log.read_text()
    lines = text.splitlines()
    errors = [k for k, line in enumerate(lines) if " ERROR " in line]
    assert lines[errors[0]].endswith(f"ERROR segfly: frame f7: render failed: ValueError: bad pixels (log: {log})")
    warning = next(k for k, line in enumerate(lines) if "RuntimeWarning: depth buffer saturated" in line)
    assert " WARNING py.warnings: " in lines[warning] and warning < errors[0]
    traceback = text[text.index("Traceback (most recent call last):") :]
    assert text.index("Traceback") > text.index("frame f7: render failed")
    assert 'raise ValueError("bad pixels")' in traceback and "in _fail_rendering" in traceback
    assert traceback.rstrip().endswith("segfly.base.logs.FrameError: frame f7: render failed: ValueError: bad pixels")
    console = capsys.readouterr().err
    assert "frame f7: render failed" in console and "Traceback" not in console  # the console keeps the message


def test_a_plain_error_logs_its_message_and_traceback(tmp_path):
    log = tmp_path / "job.log"
    with pytest.raises(OSError), logging_to(log):
        raise OSError("disk full")
    text = log.read_text()
    assert text.index(f"ERROR segfly: disk full (log: {log})") < text.index("Traceback (most recent call last):")
    assert text.rstrip().endswith("OSError: disk full")


def test_warnings_go_back_to_python_after_the_job(tmp_path):
    log = tmp_path / "job.log"
    with logging_to(log) as job:
        job.info("lifted 4 frames")
    with pytest.warns(UserWarning, match="after the job"):  # seen by the warnings machinery, not by logging
        warnings.warn("after the job", UserWarning, stacklevel=1)
    assert "lifted 4 frames" in log.read_text() and "after the job" not in log.read_text()


def test_an_expected_stop_logs_its_message_without_a_traceback_and_exits_1(tmp_path, capsys):
    """Labels to make, a geometry to improve: the message says what to do; a traceback would only hide it."""
    log = tmp_path / "job.log"
    with pytest.raises(SystemExit) as stop, logging_to(log, expected=(LookupError,)):
        raise KeyError("scene s: 3 frames need manual labels")
    assert stop.value.code == 1
    text = log.read_text()
    assert "ERROR segfly: 'scene s: 3 frames need manual labels'" in text and "Traceback" not in text
    assert "Traceback" not in capsys.readouterr().err
    with pytest.raises(ValueError), logging_to(log, expected=(LookupError,)):  # any other error: traceback kept
        raise ValueError("a bug")
    assert "Traceback (most recent call last):" in log.read_text()
