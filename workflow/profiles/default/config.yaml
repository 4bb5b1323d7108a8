# Applied automatically from the repository root.
# Reruns are decided by file modification times only: editing code, a rule or a param
# does not restart a (week-long) chain. Jobs killed mid-way are rerun on the next call.
rerun-triggers: mtime
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true
# A killed run (SIGKILL, lost node) leaves Snakemake's directory lock behind; without
# nolock the same command would refuse to start until `snakemake --unlock`. Outputs are
# written atomically, so the lock is not what protects them. Do not start two runs of
# one experiment at once.
nolock: true
