# The paper's Figure 4: sampling the path integral over the whole 0 <= t <= 6 (121 time
# points) with observations only in the assimilation window t <= 4 (the same data as
# config.yaml); everything else as the main experiment. Paper reports: f = 8.24 +- 0.09;
# prediction slightly worse than RK4 forecasting; non-Gaussianity larger.
#   snakemake --cores 2 --configfile config/config.yaml     # first, for the comparison
#   snakemake --cores 2 --configfile config/prediction.yaml
# Sampling: the paper's protocol (Metropolis after annealing), not config.yaml's HMC: with
# the window running 2 time units past the data, the posterior of the unobserved future
# is far from Gaussian, and HMC with one fixed Gauss-Newton mass matrix mixed badly there
# (measured: leapfrog steps adapted down to 0.0007-0.02, R-hat 3.1, the chains at
# different action levels; the diagnostics flagged it).
experiment: prediction
compare_with: paper   # the main experiment (config.yaml), for the RK4 forecast comparison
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
