# Local runs on one machine: snakemake --profile profiles/default all
# Uses every core; keeps going past a failed scene (e.g. a refused registration) so the others finish;
# reruns what an interrupted run left incomplete.
cores: all
keep-going: true
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true
