# DRAFT. A tiny variant of nakl.yaml that runs end to end in about a minute (tests, CI):
# the same model, stimulus, noise and weights, an 8 ms window (m = 400: 1604 path values,
# the size of test.yaml's Lorenz96 path) holding the transient spike from x0 at 1.67 ms
# and the sub-threshold response after it, a 4 ms forecast, few relaxations and
# transitions, 2 chains.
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
  kernel: hmc
  burnin: relax
  relax_starts: 2
  beta0: 1.0e-5
  relax_ladder: 6      # x 10 per rung: coarse, enough for a smoke test
  relax_transitions: 10
  hmc_warmup: 200
  hmc_leapfrog: 8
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
