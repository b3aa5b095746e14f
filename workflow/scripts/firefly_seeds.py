from segfly.base.logs import logging_to

with logging_to(snakemake.log[0]):
    from segfly.firefly.seeds import write_summary

    write_summary(dict(zip(snakemake.params.seeds, snakemake.input)), snakemake.output[0])
