"""Benchmark figures as data: each bench run appends one JSON line to ``benchmarks/history/<bench>.jsonl``
(the figures, the machine, the commit and the date), and the handbook's performance page is written from the
latest record of each bench (``make perf-docs``), so a reader sees which machine and build gave a figure.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
# The checkout's history (committed with the code it measured); an installed segfly records where it runs.
HISTORY = (REPO if (REPO / ".git").exists() else Path.cwd()) / "benchmarks" / "history"
PAGE = REPO / "docs" / "performance.md"

# What each bench measures, as the page introduces it (the benches' own docstrings say more).
ABOUT = {
    "camera": "The camera model: projection of points and undistortion of a frame's pixels (`segfly bench camera`).",
    "synth": "The synthetic world: its generation and one RGB and one thermal frame ray-cast (`segfly bench synth`).",
    "render": "The four-stage semantic renderer on one frame, one thread, beside open3d's projection of the same "
    "points, and with the confidence map (`segfly bench render`).",
    "fullres": "One full-size frame per modality rendered as the render rule does, first and later frames, "
    "with peak memory (`segfly bench fullres`).",
    "warp": "RGB_aligned: an RGB frame warped into its thermal twin (`segfly bench warp`).",
    "ingest": "Reading DJI metadata of a folder of real images (`segfly bench ingest`).",
    "dag": "Planning a scaled scene: Snakemake's dry run of a sheet of many frames (`segfly bench dag`).",
    "plan": "What a SegFly-sized sheet (20 scenes of 1,750 frames) asks of a SLURM cluster: its dry run on the SLURM "
    "profile, nothing built (`segfly bench plan`).",
    "firefly": "Firefly training steps on the CPU (`segfly bench firefly`).",
    "scale": "Whole builds of scenes of growing area: each stage's cost per frame and its growth "
    "(`segfly bench scale`).",
}


def machine() -> dict:
    """The machine a figure was measured on: CPU model, logical CPUs, memory, system and Python."""
    cpu = platform.processor() or platform.machine()
    memory_gb = None
    try:
        info = Path("/proc/cpuinfo").read_text()
        cpu = next((line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith("model name")), cpu)
        kb = next(int(line.split()[1]) for line in Path("/proc/meminfo").read_text().splitlines() if "MemTotal" in line)
        memory_gb = round(kb / 1024**2, 1)
    except (OSError, StopIteration, ValueError):
        pass
    return {
        "cpu": cpu,
        "cpus": os.cpu_count(),
        "memory_gb": memory_gb,
        "system": platform.system(),
        "python": platform.python_version(),
    }


def commit(repo: Path = REPO) -> str:
    """The checkout's commit (short), ``+changes`` where tracked files differ from it; "unknown" outside git."""
    try:
        head = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "--short=10", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        changed = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+changes" if changed else "")


def record(bench: str, figures: dict, when: datetime | None = None) -> dict:
    """One bench run's record."""
    when = when or datetime.now(timezone.utc)
    return {
        "bench": bench,
        "date": when.isoformat(timespec="seconds"),
        "commit": commit(),
        "machine": machine(),
        "argv": sys.argv[1:],
        "figures": figures,
    }


def append(entry: dict, history: Path = HISTORY) -> Path:
    """Appends ``entry`` to its bench's history as one line (one write: a record is never half there)."""
    history.mkdir(parents=True, exist_ok=True)
    path = history / f"{entry['bench']}.jsonl"
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(entry) + "\n")
    return path


def read_history(history: Path = HISTORY) -> dict[str, list[dict]]:
    """Every bench's records, oldest first, by bench name; a line that is not JSON names its file."""
    out = {}
    for path in sorted(Path(history).glob("*.jsonl")):
        records = []
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if line.strip():
                try:
                    records.append(json.loads(line))
                except json.JSONDecodeError as err:
                    raise ValueError(f"{path}:{number}: not a JSON record ({err.msg})") from None
        out[path.stem] = sorted(records, key=lambda r: r["date"])
    return out


def _flat(figures: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in figures.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flat(value, f"{name}."))
        else:
            out[name] = value
    return out


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        return ", ".join(_cell(v) for v in value)
    return "" if value is None else str(value).replace("|", "\\|")


def _tables(figures: dict) -> list[str]:
    """The figures as Markdown: groups of the same figures side by side (random and coherent order, RGB and
    thermal), the rest as figure-value rows."""
    groups = {k: _flat(v) for k, v in figures.items() if isinstance(v, dict)}
    by_keys: dict[tuple, list[str]] = {}
    for name, flat in groups.items():
        by_keys.setdefault(tuple(flat), []).append(name)
    side = max((names for names in by_keys.values() if len(names) > 1), key=len, default=[])
    rest = _flat({k: v for k, v in figures.items() if k not in side})
    lines = []
    if side:
        lines += ["| figure | " + " | ".join(side) + " |", "|---" * (len(side) + 1) + "|"]
        lines += [f"| {key} | " + " | ".join(_cell(groups[g][key]) for g in side) + " |" for key in groups[side[0]]]
        lines.append("")
    if rest:
        lines += ["| figure | value |", "|---|---|"] + [f"| {k} | {_cell(v)} |" for k, v in rest.items()] + [""]
    return lines


def _machine_line(m: dict) -> str:
    memory = f", {m['memory_gb']} GB" if m.get("memory_gb") else ""
    return f"{m['cpu']}, {m['cpus']} logical CPUs{memory}, {m['system']}, Python {m['python']}"


def performance_page(history: Path = HISTORY) -> str:
    """The handbook's performance page: the latest record of each bench, its machine, commit and date."""
    records = read_history(history)
    lines = [
        "# Performance",
        "",
        "<!-- Written by `make perf-docs` (segfly.bench.records) from benchmarks/history/*.jsonl: edit neither. -->",
        "",
        "Each table is the latest run of one bench, with the machine, commit and date it was measured on. "
        "`segfly bench <name>` runs a bench and appends its record to `benchmarks/history/<name>.jsonl`; "
        "`make perf-docs` rewrites this page. Timings are wall-clock seconds unless a figure says `cpu`; "
        "what was measured and not taken is in the decision records.",
        "",
    ]
    if not records:
        lines += ["No bench has been recorded yet.", ""]
    for bench in sorted(records, key=lambda b: (list(ABOUT).index(b) if b in ABOUT else len(ABOUT), b)):
        latest = records[bench][-1]
        lines += [f"## {bench}", "", ABOUT.get(bench, ""), ""] if bench in ABOUT else [f"## {bench}", ""]
        lines += [
            f"Measured {latest['date'][:10]} at commit `{latest['commit']}` on {_machine_line(latest['machine'])}"
            f" ({len(records[bench])} record{'s' if len(records[bench]) > 1 else ''} in the history).",
            "",
        ]
        lines += _tables(latest["figures"])
    return "\n".join(lines).rstrip("\n") + "\n"


def main() -> None:
    PAGE.write_text(performance_page())
    print(f"wrote {PAGE}")


if __name__ == "__main__":
    main()
