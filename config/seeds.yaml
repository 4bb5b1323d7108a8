# The seed ensemble: the default experiment (config.yaml: data, action, relaxation
# seeding + HMC) on 10 twin data sets with other truth and noise (twin.seed 1..10).
# Writes results/seeds/seeds.json ("reached", "total", "seeds") and seeds.tsv (report).
# A seed counts as reached when the unobserved RMSE of the conditional mean over the
# assimilation window is below 0.5 (the right basin).
#   snakemake --cores 2 --configfile config/seeds.yaml
# For the paper's protocol on the same data sets: config/seeds-paper-protocol.yaml.
experiment: seeds
mode: seeds
seeds:
  count: 10
  first: 1
  reached_rmse: 0.5
recording:
  enabled: false
