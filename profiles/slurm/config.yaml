# SLURM cluster runs: snakemake --workflow-profile profiles/slurm all
# Needs the executor plugin (pip install snakemake-executor-plugin-slurm==2.8.0, pinned in
# envs/requirements.txt). Each job is one sbatch submission; its threads become --cpus-per-task,
# mem_mb --mem and runtime (minutes) -t. Rules size mem_mb/runtime from the scene (frames per
# modality) where it matters; the per-rule values below override them on a cluster whose nodes are
# bigger or whose queue limits are tighter. Set your partition (and account, unless the cluster
# needs none) in default-resources.
executor: slurm
jobs: 100                      # jobs in the queue at once
# Cores of all queued jobs together (jobs x the most threads a job asks, set-threads below). Left out,
# Snakemake 8+ takes the cores of the machine it runs on and cuts every job's threads, and so its sbatch
# --cpus-per-task, to them (snakemake/snakemake#2997): on a 4-core login node SfM and MVS got 4, not 16.
cores: 1600
latency-wait: 60               # shared file systems show outputs late
keep-going: true
rerun-incomplete: true
retries: 1                     # one resubmission, e.g. for a node that died
printshellcmds: true
show-failed-logs: true
slurm-no-account: true         # remove and set slurm_account below where the cluster demands one
slurm-logdir: logs/slurm       # sbatch's own output; the rules' log: files stay under logs/
slurm-keep-successful-logs: false
# Without slurmdbd, sacct (the default) has no job records: use `slurm-status-command: squeue`.

default-resources:
  slurm_partition: "batch"     # <- your partition
  mem_mb: 2000
  runtime: 30

set-threads:
  synth_survey: 8
  sfm: 16
  mvs: 16
  import_reconstruction: 8
  ingest: 4
  lift_labels: 4
  register_thermal: 4

set-resources:
  sfm:
    runtime: 240
  mvs:
    runtime: 480
  lift_labels:
    mem_mb: 16000
  register_thermal:
    mem_mb: 16000
  # Firefly (firefly.enabled): full runs ask for one GPU (gpu=1 -> --gpus=1), 64 GB and 24 h per
  # stage (the paper: 23 h for 40 RGB epochs on one H100); smoke runs ask for none. Name your GPU
  # partition here:
  train_firefly_rgb:
    slurm_partition: "gpu"     # <- your GPU partition
  adapt_firefly_rgbt:
    slurm_partition: "gpu"
  finetune_firefly_thermal:
    slurm_partition: "gpu"
  evaluate_firefly:
    slurm_partition: "gpu"
