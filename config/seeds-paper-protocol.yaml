# The seed ensemble with the paper's protocol (single-site Metropolis after annealing
# beta 0.01 -> 1 over 200,000 sweeps and 100,000 settle sweeps), for comparison with
# config/seeds.yaml on the same 10 twin data sets. Recording is shortened to 200,000
# sweeps per chain (the paper: 1,200,000): which basin a chain is in is settled by the
# burn-in, and the shorter recording keeps this at about 1.5 min per seed.
#   snakemake --cores 2 --configfile config/seeds-paper-protocol.yaml
experiment: seeds-paper-protocol
mode: seeds
seeds:
  count: 10
  first: 1
  reached_rmse: 0.5
sampler:
  kernel: metropolis
  burnin: paper
  anneal_sweeps: 200000
  settle_sweeps: 100000
  thin: 100
  end_stride: 100
  trace_stride: 100
run:
  record_sweeps: 200000
  chunks: 2
recording:
  enabled: false
