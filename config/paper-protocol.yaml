# The paper's main experiment with the paper's own protocol (kernel: metropolis,
# burnin: paper, the defaults when a config omits them). config/config.yaml is the same
# posterior sampled by depi's default (relaxation seeding + HMC).
#
# The paper's main experiment (Quinn & Abarbanel, Figures 2 and 3): Lorenz96, D = 20,
# f = 8.17, m = 80 steps of dt = 0.05 (0 <= t <= 4) plus a prediction window to t = 6,
# components 0,3,5,8,10,13,15,18 observed at even n with noise sigma = 0.353,
# Rm = 8, Rf = 100; beta 0.01 -> 1 over 200,000 sweeps, 100,000 settle sweeps,
# 1,200,000 recorded sweeps.
# Paper reports: f = 8.25 +- 0.09; skewness and kurtosis near 0 in the window, growing
# in the forecast; x_19 (unobserved) tracks the truth in both windows.
experiment: paper-protocol
model:
  name: lorenz96
  D: 20
  bounds: {f: [0.0, 20.0]}
twin:
  params: {f: 8.17}
  dt: 0.05
  m: 80
  m_pred: 40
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
  anneal_sweeps: 200000
  settle_sweeps: 100000
  thin: 500
  end_stride: 100
  trace_stride: 100
  adapt_every: 100
  adapt_gain: 1.0
  target_accept: 0.4
  initial_step: 0.5
run:
  record_sweeps: 1200000
  chunks: 4
  chains: 4
  seed: 1
recording:
  enabled: true
  path_every: 1000
  moments_every: 50000
figures:
  components: [0, 19]
