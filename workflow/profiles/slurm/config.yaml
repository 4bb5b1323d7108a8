# Running the workflow on a Slurm cluster (snakemake-executor-plugin-slurm, the
# `cluster` extra: pip install -e '.[cluster]'):
#
#   snakemake --profile workflow/profiles/slurm [--configfile ...]
#
# from a login node, on a file system the compute nodes share. The default profile
# (rerun-triggers: mtime, rerun-incomplete, nolock) applies as well.
executor: slurm
# How many jobs may be queued or running at once.
jobs: 100
# Seconds to wait for an output to appear on the shared file system after a job ends.
latency-wait: 60
# A failed or cancelled job (preempted, node lost, scancel) is resubmitted this often;
# a sampling chunk restarts from the previous chunk's checkpoint, results unchanged.
retries: 2
# Without slurmdbd, sacct cannot answer and the plugin would wait forever for finished
# jobs: ask squeue instead. (Sites with accounting may delete this line.) squeue forgets
# finished jobs after MinJobAge (slurm.conf), which must be at least 3 x the next value.
slurm-status-command: squeue
slurm-init-seconds-before-status-checks: 20
default-resources:
  # Set these for your site (or on the command line: --default-resources slurm_partition=...).
  slurm_partition: debug
  # slurm_account: my_project
  mem_mb: 1000
  runtime: 10
# Per-rule resources are declared by every rule from the config (threads 1; runtime from
# the sweeps per chunk and the measured sweep rate, x3); override one rule like this:
# set-resources:
#   chunk:
#     runtime: 120
#     mem_mb: 4000
#     slurm_extra: "'--qos=long'"
