from pathlib import Path

import pandas as pd

from segfly.base.io import write_html_tables, write_optional_table, write_table
from segfly.base.logs import logging_to


def gather(paths):
    tables = [pd.read_parquet(p) for p in paths if Path(p).exists()]
    return pd.concat(tables, ignore_index=True) if tables else None


with logging_to(snakemake.log[0]):
    out = Path(snakemake.output[0]).parent
    evaluations = [Path(d) for d in snakemake.input.evaluations]
    tables = {"transfer": gather([d / "transfer.parquet" for d in evaluations])}
    write_table(out / "transfer", tables["transfer"])
    # Beside transfer when the scenes have them (compare_oracle, reconstruction, registration), else none.
    registrations = [Path(d) for d in snakemake.input.registrations]
    for name, table in (
        ("class_iou", gather([d / "class_iou.parquet" for d in evaluations])),
        ("edge_distance", gather([d / "edge_distance.parquet" for d in evaluations])),
        ("source_class_recall", gather([d / "source_class_recall.parquet" for d in evaluations])),
        ("geometry_comparison", gather([d / "geometry_comparison.parquet" for d in evaluations])),
        ("tradeoff", gather([d / "tradeoff.parquet" for d in evaluations])),
        ("resolution", gather([d / "resolution.parquet" for d in evaluations])),
        ("reconstruction", gather(snakemake.input.reconstructions)),
        ("registration_warps", gather([d / "warps.parquet" for d in registrations])),
        ("registration_poses", gather([d / "poses.parquet" for d in registrations])),
        ("registration_within_px", gather([d / "within_px.parquet" for d in registrations])),
    ):
        write_optional_table(out / name, table)
        if table is not None:
            tables[name] = table
    write_html_tables(snakemake.output.html, "Evaluation: all scenes", tables)
