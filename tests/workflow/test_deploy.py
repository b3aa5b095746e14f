"""The workflow as others deploy it: segfly imported as an installed package, the workflow used as a module."""

import ast
import importlib.metadata
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

from conftest import REPO, TEST_CONFIG

CODE = [*(REPO / "src" / "segfly").rglob("*.py"), *(REPO / "workflow" / "scripts").glob("*.py")]


def test_no_code_puts_a_folder_on_sys_path():
    """Jobs import the segfly of their environment (the venv's editable install, the conda env's pip entry)."""
    sources = [*CODE, *(REPO / "workflow" / "rules").glob("*.smk"), REPO / "Snakefile"]
    assert [str(f.relative_to(REPO)) for f in sources if "sys.path" in f.read_text()] == []


def _imported_modules(path: Path) -> set[str]:
    modules = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            modules |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            modules.add(node.module.split(".")[0])
    return modules


def _distribution(requirement: str) -> str:
    return re.split(r"[<>=!~ \[;@]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def test_every_import_of_the_package_and_scripts_is_a_declared_dependency():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    declared = {_distribution(r) for r in project["dependencies"] + project["optional-dependencies"]["firefly"]}
    third_party = set().union(*map(_imported_modules, CODE)) - set(sys.stdlib_module_names) - {"segfly"}
    owners = importlib.metadata.packages_distributions()
    undeclared = {m: owners.get(m) for m in third_party if not {d.lower() for d in owners.get(m, [m])} & declared}
    assert undeclared == {}
    assert {"laspy", "pyproj", "numpy", "open3d"} <= third_party  # the scan sees the imports


def _job_counts(plan: str) -> dict[str, int]:
    table = plan[plan.index("Job stats:") : plan.index("\ntotal")]
    return {m[1]: int(m[2]) for m in re.finditer(r"^(\w+)\s+(\d+)$", table, re.MULTILINE)}


def test_the_workflow_deployed_as_a_module_from_another_folder_plans_the_tiny_build(tmp_path):
    deployed = tmp_path / "deployed"
    shutil.copytree(TEST_CONFIG, deployed / "config")
    (deployed / "Snakefile").write_text(f'''configfile: "config/config.yaml"


module segfly:
    snakefile:
        "{REPO / "Snakefile"}"
    config:
        config


use rule * from segfly
''')
    plan = subprocess.run([sys.executable, "-m", "snakemake", "-n"], cwd=deployed, capture_output=True, text=True)
    assert plan.returncode == 0, plan.stderr[-3000:]
    shutil.copytree(TEST_CONFIG, tmp_path / "checkout" / "config")  # as `--directory .test`, outside the tree
    direct = subprocess.run(
        [
            sys.executable,
            "-m",
            "snakemake",
            "-n",
            "--snakefile",
            str(REPO / "Snakefile"),
            "--directory",
            str(tmp_path / "checkout"),
        ],
        capture_output=True,
        text=True,
    )
    assert direct.returncode == 0, direct.stderr[-3000:]
    jobs = _job_counts(plan.stdout)
    assert jobs == _job_counts(direct.stdout)  # the module plans what the checkout plans for .test/
    # two scenes, RGB labels of both and thermal labels of the RGB-T one, one dataset
    assert {rule: jobs[rule] for rule in ("synth_survey", "lift_labels", "render_labels", "all")} == {
        "synth_survey": 2,
        "lift_labels": 2,
        "render_labels": 3,
        "all": 1,
    }
