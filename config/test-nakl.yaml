# DRAFT. A tiny variant of nakl.yaml that runs end to end in seconds (tests, CI):
# the same model, stimulus, noise and weights, an 8 ms window (m = 400: 1604 path values,
# the size of test.yaml's Lorenz96 path) holding the transient spike from x0 at 1.67 ms
# and the sub-threshold response after it, a 4 ms forecast, few sweeps, 2 chains.
experiment: test-nakl
model:
  name: nakl
  D: 4
twin:
  params:
    C: 1.0
    g_Na: 120.0
    E_Na: 50.0
    g_K: 20.0
    E_K: -77.0
    g_L: 0.3
    E_L: -54.4
    V_m: -40.0
    dV_m: 15.0
    t0_m: 0.1
    t1_m: 0.4
    V_h: -60.0
    dV_h: -15.0
    t0_h: 1.0
    t1_h: 7.0
    V_n: -55.0
    dV_n: 30.0
    t0_n: 1.0
    t1_n: 5.0
  dt: 0.02
  m: 400
  m_pred: 200
  spinup_steps: 0
  x0: [-70.0, 0.1, 0.9, 0.1]
  sigma: 1.0
  observed: [0]
  obs_stride: 1
  seed: 2026
  inputs:
    I_inj: {kind: lorenz63, component: x, scale: 10.0, offset: 12.0, time_scale: 0.05, seed: 8}
action:
  Rm: 1.0
  Rf: [1.0e+4, 1.0e+8, 1.0e+8, 1.0e+8]   # YAML 1.1 reads 1.0e4 as a string: the sign is needed
  measurement: gaussian
sampler:
  hmc_integrator: leapfrog  # reflected at the parameters' bounds (split rejects there; README: The integrator)
  # The paper's protocol (Metropolis annealing, then Metropolis sweeps): it runs the whole
  # pipeline in seconds (measured, one chain, this file with the engine at 8a756fc and a
  # registered nakl: 17 s including compilation, 1,000 sweeps/s), which is this file's job;
  # it does not estimate well at this length (NaKL needs nakl.yaml's HMC). The HMC path
  # (burnin: relax) does not fit in a minute at this size with the current engine:
  # measured, 2 relaxations took 2.8 and 11.7 min and the 200 warmup transitions did not
  # finish in 10 more; an L-BFGS-B relaxation alone takes 80-150 s here even from the
  # truth (1.1 ms per gradient), at Rf from [1e2, 1e6 x3] to [1e4, 1e8 x3].
  kernel: metropolis
  burnin: paper
  beta0: 1.0e-5        # Rf0 = beta0 Rf = [0.1, 1e3, 1e3, 1e3], as nakl.yaml
  anneal_sweeps: 2000
  settle_sweeps: 500
  adapt_every: 100
  adapt_gain: 1.0
  target_accept: 0.4
  initial_step: 0.5
  thin: 2
  end_stride: 2
  trace_stride: 10
recording:
  enabled: true
  path_every: 5
  moments_every: 100
figures:
  components: [0, 1, 2, 3]
run:
  record_sweeps: 400
  chunks: 2
  chains: 2
  seed: 1
