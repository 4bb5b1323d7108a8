# A tiny variant of prediction.yaml (for CI); compares with the test experiment if it ran.
experiment: test-prediction
compare_with: test
model:
  name: lorenz96
  D: 20
  bounds: {f: [0.0, 20.0]}
twin:
  params: {f: 8.17}
  dt: 0.05
  m: 120
  m_pred: 0
  obs_until: 80
  spinup_steps: 2000
  sigma: 0.353
  observed: [0, 3, 5, 8, 10, 13, 15, 18]
  obs_stride: 2
  seed: 2026
action:
  Rm: 8.0
  Rf: 100.0
  measurement: gaussian
sampler:
  kernel: metropolis
  burnin: paper
  beta0: 0.01
  anneal_sweeps: 4000
  settle_sweeps: 1000
  thin: 20
  end_stride: 20
  trace_stride: 100
  adapt_every: 100
  adapt_gain: 1.0
  target_accept: 0.4
  initial_step: 0.5
recording:
  enabled: true
  path_every: 100
  moments_every: 1000
figures:
  components: [0, 19]
run:
  record_sweeps: 6000
  chunks: 4
  chains: 2
  seed: 1
