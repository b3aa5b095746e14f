from segfly.base.io import write_parquet
from segfly.base.logs import logging_to
from segfly.base.taxonomy import Taxonomy
from segfly.evaluate.sweep_cases import SweepSettings
from segfly.evaluate.warp_sweep import measure_case

p = snakemake.params
with logging_to(snakemake.log[0]):
    k1, tilt_deg = p.case
    table = measure_case(
        p.synthetic,
        k1,
        tilt_deg,
        SweepSettings.from_dict(p.settings),
        Taxonomy.load(p.taxonomy),
        workers=snakemake.threads,
    )
    write_parquet(snakemake.output[0], table)
