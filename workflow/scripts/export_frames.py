from pathlib import Path

import pandas as pd

from segfly.base.io import write_parquet
from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.dataset.export import export_frames
from segfly.labels.labelling import manual_label_files
from segfly.recon.gates import accepted_poor

i, p = snakemake.input, snakemake.params
with logging_to(snakemake.log[0]):
    listing = pd.read_parquet(i.listing)
    manual = manual_label_files(p.labels_dir, listing)
    aligned = Path(i.aligned[0]).parent if hasattr(i, "aligned") else None
    table = export_frames(
        pd.read_parquet(i.frames),
        p.modality,
        manual,
        Path(i.rendered[0]).parent,
        aligned,
        Taxonomy.load(p.taxonomy),
        snakemake.output.folder,
        snakemake.threads,
    )
    # Pseudo labels made from a geometry that failed its quality gates (reconstruction.accept_poor) are marked.
    poor = accepted_poor(i.gates)
    table["geometry"] = ["accepted_poor" if poor and source == "pseudo" else "passed" for source in table.label_source]
    write_parquet(snakemake.output.table, table)
