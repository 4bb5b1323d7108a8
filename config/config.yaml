# The paper's main experiment (Quinn & Abarbanel, Figures 2 and 3): Lorenz96, D = 20,
# f = 8.17, m = 80 steps of dt = 0.05 (0 <= t <= 4) plus a prediction window to t = 6,
# components 0,3,5,8,10,13,15,18 observed at even n with noise sigma = 0.353,
# Rm = 8, Rf = 100; beta 0.01 -> 1 over 200,000 sweeps, 100,000 settle sweeps,
# 1,200,000 recorded sweeps.
# Paper reports: f = 8.25 +- 0.09; skewness and kurtosis near 0 in the window, growing
# in the forecast; x_19 (unobserved) tracks the truth in both windows.
#
# The posterior is the paper's; the way of sampling it is depi's default, chosen by
# measurement (README: Sampling): each chain starts from the lowest of 16 relaxations of
# A0 (burnin: relax, which finds the right basin where annealed single-site Metropolis
# can settle in a wrong one) and samples with HMC preconditioned by the Gauss-Newton
# Hessian (kernel: hmc), whose transitions count as "sweeps" below. The paper's own
# protocol, Metropolis sweeps after annealing, is config/paper-protocol.yaml.
experiment: paper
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
  kernel: hmc
  burnin: relax
  relax_starts: 16
  relax_ladder: 20
  relax_transitions: 50
  relax_gtol: 0.1
  relax_splice: 20  # one more relaxation, spliced from the others per 20 components; at D = 20 none (README: Seeding)
  hmc_warmup: 1000
  hmc_leapfrog: 8
  hmc_step: 0.2
  hmc_jitter: 0.2
  hmc_adapt_every: 20
  hmc_target_accept: 0.8
  hmc_trajectory: 2.4  # integration time: ceil(2.4 / eps0) leapfrog steps, however far eps0 adapts (README: Scaling)
  hmc_metric_states: 0  # 0: the mass matrix is the Hessian at the minimum throughout; nakl.yaml: 20 (README: The mass matrix)
  hmc_factor_drop: 0.01  # the factor leaves out entries below 0.01 between distant components; at D = 20 none (README: The mass matrix)
  hmc_adaptation: dual-averaging  # Stan's rule; windows: the step every hmc_adapt_every transitions (README: The step)
  beta0: 0.01
  # Used by burnin: paper / kernel: metropolis only:
  anneal_sweeps: 200000
  settle_sweeps: 100000
  adapt_every: 100
  adapt_gain: 1.0
  target_accept: 0.4
  initial_step: 0.5
  thin: 10
  end_stride: 10
  trace_stride: 10
run:
  record_sweeps: 20000
  chunks: 4
  chains: 4
  seed: 1
  progress_seconds: 30  # a running sampling job's progress line on the console at most this often
recording:
  enabled: true
  path_every: 20
  moments_every: 1000
figures:
  components: [0, 19]
