"""``segfly`` command line: the package's steps without Snakemake (the workflow calls the same functions)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from segfly.base.config import ConfigError
from segfly.base.io import write_parquet
from segfly.base.logs import log_refused, logging_to
from segfly.base.taxonomy import Taxonomy, TaxonomyError
from segfly.inputs.manifest import scene_manifest, summary
from segfly.inputs.survey import SurveyError, read_yaml

DEFAULT_TAXONOMY = "config/taxonomy.yaml"
CAMERAS_HELP = "YAML of DJI cameras over the camera table (its form: MODEL: {rgb|thermal: {sensor_mm, pixels, ...}})"


def _synth(args) -> None:
    from segfly.synth import SynthConfig, generate_survey

    settings = {}
    if args.config:
        synthetic = (read_yaml(args.config) or {}).get("synthetic", {})
        settings = {k: v for k, v in synthetic.items() if k != "scenes"}
        settings.update(synthetic.get("scenes", {}).get(args.scene, {}))
    settings.update(seed=args.seed, thermal=args.thermal)
    for item in args.set or []:
        key, equals, value = item.partition("=")
        if not equals:
            raise ConfigError(f"--set {item}: give KEY=VALUE, e.g. size_m=80")
        try:
            settings[key] = yaml.safe_load(value)
        except yaml.YAMLError as err:
            raise ConfigError(f"--set {item}: {value!r} is not a YAML value ({err})") from None
    generate_survey(
        args.out,
        args.scene,
        SynthConfig.from_dict(settings),
        Taxonomy.load(args.taxonomy),
        workers=args.workers,
        force=args.force,
    )


def _validate(args) -> None:
    frames = scene_manifest(
        args.scene or Path(args.survey).name,
        args.survey,
        Taxonomy.load(args.taxonomy),
        split=args.split,
        decode_images=args.decode,
    )
    print(summary(frames).to_string(index=False))
    if args.out:
        write_parquet(args.out, frames)


def _outputs_and_inputs(args) -> tuple[list[str], list[str]]:
    """What a command writes and what it reads (files or folders), as given on its command line."""
    log = [args.log] if args.log else []
    if args.command == "synth":
        return [args.out, *log], [p for p in (args.config, args.taxonomy) if p]
    if args.command == "ingest":
        return [p for p in (args.out, *log) if p], [args.survey, args.taxonomy]
    cameras = [args.cameras] if getattr(args, "cameras", None) else []
    if args.command == "check":
        return [_plot_path(args), *log], [args.folder, *cameras]
    if args.command == "ingest-dji":  # the survey folder: the ingest's own checks (dji.ingest.check_output_folder)
        return log, [args.folder, *cameras]
    if args.command == "firefly":
        return [args.out, *log], [args.dataset, args.config, *(args.start or [])]
    if args.command == "publish":
        return [args.out, *log], [args.dataset]
    return log, []


def _writes_onto_inputs(args) -> str | None:
    """Why a command would write onto or into one of its inputs (None when it does not)."""
    outputs, inputs = _outputs_and_inputs(args)
    from segfly.project.ownership import relation

    for output in outputs:
        for given in inputs:
            how = relation(Path(output).resolve(), Path(given).resolve())
            if how:
                return (
                    f"{output}: {how} the input {given}: segfly never writes onto or into what it reads "
                    "(refused; write it elsewhere)"
                )
    return None


def _plot_path(args) -> str:
    """Where ``segfly check`` draws the flight plan: --plot, else <folder name>-flight-plan.png here."""
    return args.plot or f"{Path(args.folder).resolve().name}-flight-plan.png"


def _dji_settings(args):
    """The DJI ingest's settings: the camera table extended by ``--cameras`` (a YAML file of its form)."""
    from segfly.inputs.dji.ingest import IngestSettings

    return IngestSettings(cameras=(read_yaml(args.cameras) or {}) if args.cameras else {})


def _ingest_dji(args) -> None:
    from segfly.inputs.dji.ingest import ingest_folder

    report = ingest_folder(
        args.folder, args.out, args.scene or Path(args.out).name, _dji_settings(args), force=args.force
    )
    print(f"{len(report)} image(s) skipped" + (f"; see {Path(args.out) / 'ingest_report.md'}" if len(report) else ""))


def _check(args) -> None:
    from segfly.inputs.dji.check import check_folder, plot_flight

    check = check_folder(args.folder, _dji_settings(args))
    print(check.text())
    plot = _plot_path(args)
    plot_flight(check, plot)
    print(f"Flight plan: {plot}")


def _publish(args) -> None:
    from segfly.dataset.publish import check_output_folder, publish

    check_output_folder(args.out, args.force)
    configs = publish(args.dataset, args.out, args.name)
    for config, splits in configs.items():
        print(f"{config}: " + ", ".join(f"{split} ({len(shards)} shard(s))" for split, shards in splits.items()))
    print(f"Hub-ready copy: {args.out} (upload it with `huggingface-cli upload <repo> {args.out} --repo-type dataset`)")


def _firefly(args) -> None:
    from segfly.firefly import pipeline

    taxonomy = Taxonomy.load(args.taxonomy)
    if not Path(args.config).exists():
        raise FileNotFoundError(f"{args.config}: no workflow config to read the firefly section from (--config)")
    section = yaml.safe_load(Path(args.config).read_text()).get("firefly") or {}
    run = "smoke" if args.smoke else f"cpu-seed{args.seed}" if args.cpu else "full"
    try:
        cfg = pipeline.FireflyConfig.from_workflow(section, run, taxonomy)
    except ConfigError as err:
        raise ConfigError(f"{args.config}: {err}") from None
    if args.stage not in ("pretrain", "rgb", "evaluate") and not args.start:
        raise ValueError(f"firefly {args.stage}: --from the previous stage's folder is needed")
    pipeline.run_named(args.stage, args.dataset, args.out, cfg, taxonomy, args.start or (), args.labels, args.regime)


def _bench(args) -> None:
    from segfly.bench import run as bench

    bench.main(args.bench_args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="segfly", description=__doc__)
    parser.add_argument("--taxonomy", default=DEFAULT_TAXONOMY, help="class taxonomy YAML (default: %(default)s)")
    parser.add_argument("--log", help="also write the log to this file (a new file, or appended to a segfly log)")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("synth", help="generate a synthetic survey (images, poses, calibration, truth/)")
    p.add_argument("out", help="survey folder to create")
    p.add_argument("--scene", default="synthetic", help="scene name (default: %(default)s)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--thermal", action="store_true", help="fly an unsynchronised thermal camera too")
    p.add_argument("--config", help="workflow config whose `synthetic:` section (and per-scene overrides) to use")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override one setting, e.g. size_m=80")
    p.add_argument("--workers", type=int, default=2, help="rendering processes (default: %(default)s)")
    p.add_argument("--force", action="store_true", help="replace an output folder holding something else")
    p.set_defaults(func=_synth)

    p = sub.add_parser("ingest", help="validate a survey folder and write its frame manifest")
    p.add_argument("survey", help="survey folder in segfly's input format")
    p.add_argument("--scene", help="scene name (default: the folder's name)")
    p.add_argument("--split", default="train", choices=["train", "val", "test"])
    p.add_argument("--decode", action="store_true", help="decode every image fully, not only its header")
    p.add_argument("-o", "--out", help="frames.parquet to write (default: only validate and print counts)")
    p.set_defaults(func=_validate)

    p = sub.add_parser("ingest-dji", help="turn a folder of DJI images (EXIF GPS, DJI XMP) into a survey folder")
    p.add_argument("folder", help="DJI images (searched recursively; never modified)")
    p.add_argument("out", help="survey folder to write (images are linked, not copied)")
    p.add_argument("--scene", help="scene name (default: the output folder's name)")
    p.add_argument("--cameras", help=CAMERAS_HELP)
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an output folder that holds something other than this ingest's earlier output",
    )
    p.set_defaults(func=_ingest_dji)

    p = sub.add_parser(
        "check", help="read a DJI folder before a build: cameras, RTK, levels, overlaps, gaps, a verdict (seconds)"
    )
    p.add_argument("folder", help="DJI images (searched recursively; never modified)")
    p.add_argument("--plot", help="flight-plan picture to write (default: <folder name>-flight-plan.png here)")
    p.add_argument("--cameras", help=CAMERAS_HELP)
    p.set_defaults(func=_check)

    p = sub.add_parser(
        "publish",
        help="a Hub-ready copy of an exported dataset: Parquet shards with the images, the card, croissant.json",
    )
    p.add_argument("dataset", help="the exported dataset (results/dataset: the card, indices, RGB/, thermal/)")
    p.add_argument("out", help="folder to write (what `huggingface-cli upload` would send; nothing is uploaded)")
    p.add_argument("--name", default="segfly-dataset", help="the dataset's name in croissant.json")
    p.add_argument("--force", action="store_true", help="replace an output folder holding something else")
    p.set_defaults(func=_publish)

    p = sub.add_parser(
        "firefly", help="train or evaluate Firefly on a dataset in SegFly's layout (ours or the download)"
    )
    p.add_argument(
        "stage",
        choices=["pretrain", "rgb", "adapt", "thermal", "fusion", "evaluate"],
        help="pretrain: the stand-in encoder of --cpu runs (writes <out>/encoder.pt)",
    )
    p.add_argument("--dataset", required=True, help="dataset root (RGB/, thermal/, statistics/)")
    p.add_argument("--out", required=True, help="folder of this stage (resumes from its last.pt)")
    p.add_argument("--from", dest="start", nargs="+", help="previous stage's folder (evaluate: every model folder)")
    p.add_argument("--labels", default="pseudo", choices=["pseudo", "manual"], help="rgb: supervision regime")
    p.add_argument("--regime", default="adapted", choices=["scratch", "pretrained", "adapted"], help="thermal regime")
    p.add_argument(
        "--config",
        default="config/config.yaml",
        help="workflow config whose `firefly:` section to use (default: %(default)s)",
    )
    p.add_argument("--smoke", action="store_true", help="the smoke settings: tiny random ViT, a few CPU steps")
    p.add_argument(
        "--cpu",
        action="store_true",
        help="the cpu settings (firefly.cpu): the stand-in encoder, every regime at a small size",
    )
    p.add_argument("--seed", type=int, default=0, help="--cpu: the run's seed (default: %(default)s)")
    p.set_defaults(func=_firefly)

    p = sub.add_parser(
        "bench",
        help="benchmarks of the hot paths: segfly bench "
        "[all|camera|synth|render|warp|ingest|dag] [--points N --width W --height H]",
        add_help=False,
    )
    p.add_argument("bench_args", nargs=argparse.REMAINDER)
    p.set_defaults(func=_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    refused = _writes_onto_inputs(args) or (log_refused(args.log) if args.log else None)
    if refused:
        print(f"segfly: {refused}", file=sys.stderr)
        return 1
    try:
        with logging_to(args.log, append=True):
            args.func(args)
    except (SurveyError, TaxonomyError, ValueError, OSError):
        return 1  # logging_to has reported the error
    return 0


if __name__ == "__main__":
    sys.exit(main())
