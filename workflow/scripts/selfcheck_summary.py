from pathlib import Path

import pandas as pd

from segfly.base.io import write_html_tables, write_table
from segfly.base.logs import logging_to
from segfly.render.confidence.selfcheck import with_truth

i = snakemake.input
with logging_to(snakemake.log[0]) as log:
    selfchecks = [pd.read_parquet(p) for p in i.selfchecks]
    if selfchecks:
        summary = pd.concat(selfchecks, ignore_index=True)
        # What each scene's estimate is compared with: a synthetic scene's truth, a real scene's held-out labels.
        truths = [pd.read_parquet(Path(d) / "transfer.parquet").assign(truth="synthetic truth") for d in i.evaluations]
        truths += [
            pd.read_parquet(Path(d) / "held_out.parquet").assign(truth="held-out manual labels") for d in i.held_out
        ]
        table = with_truth(summary, pd.concat(truths, ignore_index=True) if truths else None)
    else:  # no scene's cloud is lifted (thermal-only flights, classified clouds)
        log.info("no scene's semantic cloud is lifted from manual labels: nothing to self-check")
        table = pd.DataFrame({"scene": pd.Series(dtype=object)})
    write_table(Path(snakemake.output.table).with_suffix(""), table)
    write_html_tables(snakemake.output.html, "Leave-one-source-out self-check: all scenes", {"selfcheck": table})
