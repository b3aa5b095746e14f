from segfly.io import write_parquet
from segfly.logs import logging_to
from segfly.register.sweep_cases import SweepSettings
from segfly.register.warp_sweep import measure_case
from segfly.taxonomy import Taxonomy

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
