# A tiny seed ensemble for tests and CI: 2 twin data sets, short runs.
experiment: test-seeds
mode: seeds
seeds:
  count: 2
  first: 1
sampler:
  relax_starts: 2
  relax_ladder: 4
  relax_transitions: 10
  hmc_warmup: 100
  thin: 2
  end_stride: 2
  trace_stride: 10
run:
  record_sweeps: 200
  chunks: 2
  chains: 2
recording:
  enabled: false
