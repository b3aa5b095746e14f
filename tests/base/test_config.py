"""Start-up checks: the config schema against the settings dataclasses, typos and wrong types named by key,
and the scene sheet's columns and rows named, before any job runs."""

import copy
import dataclasses
import importlib
import re
import types
import typing

import pytest
import yaml
from conftest import REPO
from support.projects import SHEET, make_project, snakemake

from segfly.base.config import ConfigError, check_config, config_problems, load_schema
from segfly.project.scenes import read_scene_sheet

SCHEMA_PATH = REPO / "workflow" / "schemas" / "config.schema.yaml"
SHEET_SCHEMA = REPO / "workflow" / "schemas" / "scenes.schema.yaml"
SCHEMA = load_schema(SCHEMA_PATH)

# Every settings dataclass the config reaches: (section, dataclass, fields set elsewhere, keys that are no field).
SECTIONS = [
    ("synthetic", "segfly.synth.SynthConfig", {"seed", "thermal"}, {"scenes"}),  # seed, thermal: the sheet's
    ("synthetic.scenes.*", "segfly.synth.SynthConfig", {"seed", "thermal"}, set()),
    ("render.rgb", "segfly.render.semantic.RenderSettings", set(), set()),
    ("render.thermal", "segfly.render.semantic.RenderSettings", set(), set()),
    ("reconstruction.sfm.rgb", "segfly.recon.sfm.SfmSettings", set(), set()),
    ("reconstruction.sfm.thermal", "segfly.recon.sfm.SfmSettings", set(), set()),
    ("reconstruction.mvs", "segfly.recon.mvs_cpu.MvsSettings", set(), {"rgb", "thermal"}),
    ("reconstruction.mvs.rgb", "segfly.recon.mvs_cpu.MvsSettings", set(), set()),
    ("reconstruction.mvs.thermal", "segfly.recon.mvs_cpu.MvsSettings", set(), set()),
    ("registration.icp", "segfly.geometry.icp.IcpSettings", set(), set()),
    ("reconstruction.gates", "segfly.recon.gates.GateSettings", set(), set()),
    ("registration.warp_sweep", "segfly.evaluate.warp_sweep.SweepSettings", set(), set()),
    ("registration.feature_check", "segfly.register.feature_check.FeatureCheckSettings", set(), set()),
    ("semantic.clouds.*", "segfly.labels.classified.CloudSource", set(), {"manual_labels"}),
    ("semantic.clouds.*.icp", "segfly.geometry.icp.IcpSettings", set(), set()),
    ("lift", "segfly.labels.lift.LiftSettings", set(), {"class_prior"}),
    ("selfcheck", "segfly.render.confidence.selfcheck.SelfcheckSettings", set(), set()),
    (
        "firefly",
        "segfly.firefly.pipeline.FireflyConfig",
        {"class_ids"},
        {"enabled", "rgb_regimes", "thermal_regimes", "smoke", "cpu"},
    ),
    ("firefly.train", "segfly.firefly.train.TrainSettings", set(), set()),
    ("firefly.smoke.train", "segfly.firefly.train.TrainSettings", set(), set()),
    ("firefly.cpu.train", "segfly.firefly.train.TrainSettings", set(), set()),
    ("firefly.pretrain", "segfly.firefly.standin.PretrainSettings", set(), set()),
    ("firefly.cpu.pretrain", "segfly.firefly.standin.PretrainSettings", set(), set()),
]


def dataclass_of(name: str) -> type:
    """The class at a dotted path; Firefly's need the optional PyTorch extra."""
    module, cls = name.rsplit(".", 1)
    if module.startswith("segfly.firefly"):
        pytest.importorskip("torch")
    return getattr(importlib.import_module(module), cls)


def node(path: str) -> dict:
    """The schema of a dotted config path (``*``: any key of a map), $refs followed."""
    schema = SCHEMA
    for part in path.split("."):
        schema = schema["additionalProperties"] if part == "*" else schema["properties"][part]
        schema = resolve(schema)
    return schema


def resolve(schema: dict) -> dict:
    while "$ref" in schema:
        schema = {
            **SCHEMA["$defs"][schema["$ref"].rsplit("/", 1)[1]],
            **{k: v for k, v in schema.items() if k != "$ref"},
        }
    return schema


def json_types(hint) -> set[str]:
    """The JSON types a field annotated ``hint`` takes."""
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        return set().union(*(json_types(h) for h in typing.get_args(hint)))
    origin = typing.get_origin(hint) or hint
    if dataclasses.is_dataclass(origin) or origin is dict:
        return {"object"}
    return {
        type(None): {"null"},
        bool: {"boolean"},
        int: {"integer"},
        float: {"number"},
        str: {"string"},
        list: {"array"},
        tuple: {"array"},
    }[origin]


def default_of(field: dataclasses.Field):
    value = field.default_factory() if field.default_factory is not dataclasses.MISSING else field.default
    return list(value) if isinstance(value, tuple) else value


@pytest.mark.parametrize("section, cls, elsewhere, extra", SECTIONS, ids=[s[0] for s in SECTIONS])
def test_each_settings_section_of_the_schema_is_its_dataclass(section, cls, elsewhere, extra):
    """Names, JSON types and (where the schema states one) defaults equal the dataclass's fields."""
    cls, schema = dataclass_of(cls), node(section)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in elsewhere}
    assert schema["additionalProperties"] is False
    assert set(schema["properties"]) == set(fields) | extra
    hints = typing.get_type_hints(cls)
    for name, field in fields.items():
        spec = resolve(schema["properties"][name])
        declared = spec["type"] if isinstance(spec["type"], list) else [spec["type"]]
        assert set(declared) == json_types(hints[name]), f"{section}.{name}"
        if "default" in spec and not isinstance(spec["default"], dict):
            assert spec["default"] == default_of(field), f"{section}.{name}"


def test_the_smoke_overrides_are_firefly_fields():
    smoke = node("firefly.smoke")["properties"]
    full = node("firefly")["properties"]
    assert set(smoke) <= set(full) and all(resolve(smoke[k])["type"] == resolve(full[k])["type"] for k in smoke)


def test_every_settings_dataclass_named_in_the_schema_is_held_equal_to_it():
    named = set(re.findall(r"segfly\.[\w.]+?\.([A-Z]\w+)", SCHEMA_PATH.read_text()))
    missing = named - {cls.rsplit(".", 1)[1] for _, cls, _, _ in SECTIONS}
    assert not missing, f"add a SECTIONS row for {sorted(missing)}: the schema names them as settings"


def _objects(schema: dict, path: str = ""):
    yield path, schema
    for key, sub in schema.get("properties", {}).items():
        yield from _objects(sub, f"{path}.{key}")
    if isinstance(schema.get("additionalProperties"), dict):
        yield from _objects(schema["additionalProperties"], f"{path}.*")
    for key, sub in schema.get("$defs", {}).items():
        yield from _objects(sub, f"$defs.{key}")


def test_every_section_refuses_unknown_keys_and_every_default_is_valid():
    from jsonschema import Draft202012Validator

    for path, schema in _objects(SCHEMA):
        if resolve(schema).get("type") == "object":
            assert "additionalProperties" in resolve(schema), path  # false, or the schema of a map's values
        if "default" in schema:
            rest = {**{k: v for k, v in schema.items() if k != "default"}, "$defs": SCHEMA["$defs"]}
            assert not list(Draft202012Validator(rest).iter_errors(schema["default"])), path


def test_every_config_key_is_described():
    """The schema documents the config: every key (and every shared definition) has a description, its own or,
    for a $ref, its definition's; a map's values are described by the map."""
    missing = [
        path
        for path, schema in _objects(SCHEMA)
        if path and not path.endswith(".*") and "description" not in resolve(schema)
    ]
    assert missing == []


def _config() -> dict:
    return yaml.safe_load((REPO / "config" / "config.yaml").read_text())


def _merged(base: dict, top: dict) -> dict:
    """``top`` over ``base`` as Snakemake merges a --configfile."""
    out = copy.deepcopy(base)
    for key, value in top.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def test_the_shipped_configs_and_sheets_are_valid():
    config = _config()
    assert config_problems(config, SCHEMA) == []
    brighton = _merged(config, yaml.safe_load((REPO / "config" / "brighton.yaml").read_text()))
    assert config_problems(brighton, SCHEMA) == []
    dji = _merged(config, yaml.safe_load((REPO / "config" / "synth_dji.yaml").read_text()))
    assert config_problems(dji, SCHEMA) == []
    for sheet in ("scenes.tsv", "brighton_scenes.tsv", "synth_dji_scenes.tsv"):
        assert len(read_scene_sheet(REPO / "config" / sheet, SHEET_SCHEMA, "resources/surveys"))


def _set(config: dict, path: str, value) -> dict:
    *parents, key = path.split(".")
    target = config
    for part in parents:
        target = target.setdefault(part, {})
    target[key] = value
    return config


TYPOS = [  # (misspelt key, a key it lists as allowed)
    ("synthetic.size_mm", "size_m"),
    ("synthetic.rgb_camera.fxx", "fx"),
    ("synthetic.thermal_camera.k4", "k3"),
    ("synthetic.scenes.synth_rgbt.tilt", "tilt_deg"),
    ("synthetic.seed", "size_m"),  # the sheet's, not the config's
    ("render.rgb.splat_radus", "splat_radius"),
    ("render.thermal.tau", "tau_m"),
    ("reconstruction.sfm.thermal.rouns", "rounds"),
    ("reconstruction.mvs.scael", "scale"),
    ("reconstruction.mvs.rgb.scael", "scale"),
    ("registration.icp.voxel_m", "voxels_m"),
    ("lift.tolerance", "tolerance_m"),
    ("sources.cell", "cell_m"),
    ("geometry.oracle.stide", "stride"),
    ("firefly.train.epoch", "epochs"),
    ("firefly.smoke.train.lr_", "lr"),
    ("evaluation.tradeoff_frame", "tradeoff_frames"),
    ("lfit", "lift"),
]


@pytest.mark.parametrize("key, allowed", TYPOS, ids=[t[0] for t in TYPOS])
def test_a_misspelt_key_is_named_where_it_is_with_the_allowed_keys(key, allowed):
    problems = config_problems(_set(_config(), key, 1), SCHEMA)
    section = key.rsplit(".", 1)[0] if "." in key else None
    where = f"allowed in {section}: " if section else "allowed at the top level: "
    assert len(problems) == 1 and problems[0].startswith(f"{key}: unknown key"), problems
    assert where in problems[0] and allowed in problems[0].split(where)[1].split(", ")


WRONG = [  # (key, value, message)
    ("synthetic.size_m", "100", "synthetic.size_m: '100' is not of type 'number'"),
    (
        "synthetic.rgb_camera",
        {"width": 10, "height": 10, "fy": 9, "cx": 5, "cy": 5},
        "synthetic.rgb_camera: 'fx' is a required property",
    ),
    (
        "synthetic.scenes.synth_rgbt.altitudes_m",
        40,
        "synthetic.scenes.synth_rgbt.altitudes_m: 40 is not of type 'array'",
    ),
    ("render.thermal.splat_radius", 1.5, "render.thermal.splat_radius: 1.5 is not of type 'integer'"),
    ("render.rgb.occlusion", "yes", "render.rgb.occlusion: 'yes' is not of type 'boolean'"),
    ("reconstruction.mvs.scale", "half", "reconstruction.mvs.scale: 'half' is not of type 'number'"),
    ("reconstruction.sfm.rgb.start", "incremntal", "reconstruction.sfm.rgb.start: 'incremntal' is not one of"),
    ("registration.icp.voxels_m", 0.4, "registration.icp.voxels_m: 0.4 is not of type 'array'"),
    ("lift.window", 0, "lift.window: 0 is less than the minimum of 1"),
    ("lift.class_prior", "frequency", "lift.class_prior: 'frequency' is none of: occufly, scene or a non-empty list"),
    ("lift.visibility", "mvs", "lift.visibility: 'mvs' is not one of ['auto', 'correspondences', 'zbuffer']"),
    ("firefly.train.betas", [0.9], "firefly.train.betas: [0.9] is too short"),
    ("render", [], "render: [] is not of type 'object'"),
]


@pytest.mark.parametrize("key, value, message", WRONG, ids=[w[0] for w in WRONG])
def test_a_wrong_type_is_named_by_key(key, value, message):
    problems = config_problems(_set(_config(), key, value), SCHEMA)
    assert len(problems) == 1 and problems[0].startswith(message), problems


def test_check_config_names_the_files_and_every_problem():
    config = _set(_set(_config(), "render.rgb.splat_radus", 2), "reconstruction.mvs.scale", "half")
    with pytest.raises(ConfigError) as err:
        check_config(config, SCHEMA_PATH, ["config/config.yaml", "mine.yaml"])
    lines = str(err.value).splitlines()
    assert lines[0] == "config/config.yaml, mine.yaml: 2 problem(s) in the configuration:"
    assert lines[1].strip().startswith("reconstruction.mvs.scale: 'half'")
    assert lines[2].strip().startswith("render.rgb.splat_radus: unknown key (did you mean splat_radius?)")


# ---- the scene sheet


def _sheet(tmp_path, text: str):
    (tmp_path / "scenes.tsv").write_text(text)
    return read_scene_sheet(tmp_path / "scenes.tsv", SHEET_SCHEMA, "resources/surveys")


SHEETS = [  # (sheet text, message)
    (
        SHEET.replace("environment", "enviroment"),
        "scenes.tsv: unknown column 'enviroment' (did you mean environment?); the columns are: scene, survey, dji, "
        "synthetic, format, seed, split, season, environment (required: scene, split)",
    ),
    (
        SHEET.replace("\t", " "),
        "scenes.tsv: the scene sheet must be tab-separated; its header was read as 1 column(s): "
        "['scene survey synthetic seed split season environment'] (separate the columns with tabs, not spaces)",
    ),
    (
        "scene\tsurvey  synthetic\tsplit\nx\t\trgb\ttrain\n",
        "the scene sheet must be tab-separated; its header was "
        "read as 3 column(s): ['scene', 'survey  synthetic', 'split']",
    ),
    ("scene\tsynthetic\nx\trgb\n", "scenes.tsv: missing column(s) split; the columns are: "),
    (
        SHEET.replace("\ttrain\t", "\ttraining\t"),
        "scenes.tsv: row 1 (scene 'tiny_rgb'): split: 'training' is not one of ['train', 'val', 'test']",
    ),
    (
        SHEET.replace("tiny_rgbt\t", "tiny rgbt\t"),
        "scenes.tsv: row 2 (scene 'tiny rgbt'): scene: 'tiny rgbt' does not match",
    ),
    (SHEET + "tiny_rgb\t\trgb\t5\tval\t\t\n", "scenes.tsv: duplicated scene names: ['tiny_rgb']"),
    ("", "scenes.tsv: the scene sheet is empty"),
    (
        "scene\tdji\tformat\tsplit\nfield\tdji_images\tdji\ttest\n",
        "scenes.tsv: scene field: format dji is how a synthetic scene is written; leave it empty for a survey or dji "
        "folder",
    ),
    (SHEET + "extra\t\trgb\t5\tval\t\t\t\tmore\n", "scenes.tsv: not a tab-separated sheet: Error tokenizing data"),
]


@pytest.mark.parametrize(
    "text, message",
    SHEETS,
    ids=[
        "misspelt column",
        "spaces",
        "spaces in one cell of the header",
        "missing column",
        "bad value",
        "bad name",
        "duplicate",
        "empty",
        "format of a real scene",
        "too many cells",
    ],
)
def test_a_bad_scene_sheet_is_named_with_its_problem(tmp_path, text, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        _sheet(tmp_path, text)


def test_a_missing_scene_sheet_names_its_path(tmp_path):
    with pytest.raises(ConfigError, match=re.escape(f"{tmp_path}/none.tsv: no such scene sheet (looked for")):
        read_scene_sheet(tmp_path / "none.tsv", SHEET_SCHEMA, "resources/surveys")


def test_the_sheet_fills_in_left_out_columns_and_where_each_survey_lies(tmp_path):
    sheet = _sheet(
        tmp_path, "scene\tsurvey\tsynthetic\tsplit\n# a comment\nfield\tdata/field\t\tval\nsim\t\trgb\ttest\n"
    )
    assert list(sheet.index) == ["field", "sim"]
    assert sheet.survey.tolist() == ["data/field", "resources/surveys/sim"]
    assert sheet.dji.tolist() == ["", ""] and sheet.seed.tolist() == ["0", "0"]
    assert sheet.environment.tolist() == ["", ""]


def test_a_synthetic_scene_of_format_dji_is_a_dji_folder_to_the_workflow(tmp_path):
    sheet = _sheet(tmp_path, "scene\tsynthetic\tformat\tsplit\nmavic\trgbt\tdji\ttest\nsim\trgb\tsurvey\ttest\n")
    assert sheet.dji.tolist() == ["resources/dji/mavic", ""] and sheet.synthetic.tolist() == ["rgbt", "rgb"]
    assert sheet.survey.tolist() == ["resources/surveys/mavic", "resources/surveys/sim"]  # ingest_dji's output


# ---- the same at start-up: Snakemake stops before any job, with the message

START_UP = [  # (sheet, config changes, message lines)
    (
        SHEET,
        {"synthetic": {"size_mm": 40}},
        [
            "config/config.yaml: 1 problem(s) in the configuration:",
            "synthetic.size_mm: unknown key (did you mean size_m?); allowed in synthetic: altitudes_m,",
        ],
    ),
    (SHEET, {"render": {"rgb": {"splat_radius": "2"}}}, ["render.rgb.splat_radius: '2' is not of type 'integer'"]),
    (SHEET.replace("\t", " "), {}, ["config/scenes.tsv: the scene sheet must be tab-separated"]),
    (SHEET.replace("environment", "enviroment"), {}, ["config/scenes.tsv: unknown column 'enviroment'"]),
    (SHEET, {"scenes": "config/other.tsv"}, ["config/other.tsv: no such scene sheet (looked for"]),
]


@pytest.mark.parametrize(
    "sheet, changes, lines",
    START_UP,
    ids=["synthetic typo", "render type", "spaces", "misspelt column", "missing sheet"],
)
def test_snakemake_stops_at_start_up_naming_the_problem_and_builds_nothing(tmp_path, sheet, changes, lines):
    root = make_project(tmp_path / "project", sheet, **changes)
    before = sorted(p.relative_to(root) for p in root.rglob("*"))
    run = snakemake(root, "-j1", "all")  # a real run, not a dry one: it must stop before the first job
    out = run.stdout + run.stderr
    assert run.returncode != 0
    for line in lines:
        assert line in out, out
    assert "Traceback" not in out and "site-packages" not in out, out
    after = sorted(p.relative_to(root) for p in root.rglob("*") if ".snakemake" not in p.parts)
    assert after == before


def test_segfly_firefly_refuses_a_misspelt_key_of_the_config_it_reads(tmp_path, capsys):
    """`segfly firefly --config` reads the firefly section alone, without the workflow's start-up check."""
    pytest.importorskip("torch")
    from segfly.cli import main

    config = _set(_set(_config(), "firefly.train.epochz", 3), "firefly.smoke.encodr", "tiny")
    (tmp_path / "mine.yaml").write_text(yaml.safe_dump(config))
    assert (
        main(
            [
                "firefly",
                "rgb",
                "--dataset",
                str(tmp_path / "dataset"),
                "--out",
                str(tmp_path / "rgb"),
                "--smoke",
                "--config",
                str(tmp_path / "mine.yaml"),
            ]
        )
        == 1
    )
    err = capsys.readouterr().err
    assert (
        f"{tmp_path / 'mine.yaml'}: firefly.train.epochz: unknown key (did you mean epochs?); allowed in "
        "firefly.train: amp, batch_size," in err
    ), err
    assert (
        "; firefly.smoke.encodr: unknown key (did you mean encoder?); allowed in firefly.smoke: cache_inputs, encoder,"
    ) in err
    assert "Traceback" not in err and not (tmp_path / "rgb").exists()


def test_config_readme_is_the_schemas_written_out():
    """config/README.md documents every key and sheet column as the schemas state them (make config-docs)."""
    from segfly.project.config_reference import render

    page = render(SCHEMA_PATH, REPO / "workflow" / "schemas" / "scenes.schema.yaml")
    assert (REPO / "config" / "README.md").read_text() == page, "run `make config-docs`"
    for key in ("reconstruction.heal", "ingest.cameras", "synthetic.dji_model", "semantic.clouds.<name>.scene"):
        assert f"| `{key}` |" in page
