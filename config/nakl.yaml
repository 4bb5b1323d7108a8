# DRAFT (the lead wires in model.name: nakl, twin.x0, twin.inputs and per-component Rf).
# The NaKL neuron twin experiment of the path-integral / variational data-assimilation
# literature (Toth et al. 2011; the precision-annealing HMC examples): the states
# (V, m, h, n) and all 19 parameters estimated from noisy V alone, over a 100 ms window
# (5,000 steps of dt = 0.02 ms), driven by a known chaotic current; then a 100 ms RK4
# forecast checked on spike times. Settings of depi/models/nakl.py (TRUE_PARAMS, X0) and
# shared NAKL.md.
#
# Measured with the twin's own RK4 (u at half steps = mean of the grid values), dt = 0.02:
#   window 0..100 ms: 8 spikes (V crossing 0 mV upwards at 1.67 [the transient from x0],
#     13.06, 22.65, 35.43, 58.80, 72.86, 88.00, 98.05 ms), 2 sub-threshold stretches
#     longer than 15 ms (38.5 ms in all), V < -50 mV 76 % of the time.
#   forecast 100..200 ms: 6 spikes (118.99, 129.70, 150.43, 164.78, 181.37, 191.19 ms),
#     3 sub-threshold stretches > 15 ms (56.3 ms).
#   V in [-77.5, 49.0] mV, every spike peaks above +37 mV; m, h, n stay in [0.0067, 0.99994];
#   all finite. Spike times agree with dt = 0.01 and 0.005 to 0.001 ms (dt = 0.02 is
#   converged); the trapezoidal (action) discretisation of the true model stays within
#   0.08 mV rms (1.1 mV max, on an upstroke) of the RK4 truth, spike times within 0.002 ms,
#   far below the 1 mV noise: the action's discretisation does not bias the estimate.
#   Local identifiability (Cramer-Rao bound at the truth, V observed every step, sd 1 mV,
#   exact model): every parameter's relative sd <= 3.2 % (worst t1_h; condition number
#   1.6e7). A constant current (15 uA/cm^2, tonic spiking) instead: g_K's relative sd 52,
#   condition number 2.5e16 -- not identifiable, as NAKL.md warns.
experiment: nakl
model:
  name: nakl
  D: 4
  # bounds: the model's defaults (depi/models/nakl.py PARAMETERS: wide physiological
  # ranges; every tau >= 0.01 ms, so dt / tau <= 2 keeps RK4 stable for any draw; widths
  # keep their signs).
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
  dt: 0.02          # ms; the trapezoidal rule needs it this small for 1 ms spikes
  m: 5000           # 100 ms window
  m_pred: 5000      # 100 ms forecast, scored on spike times
  spinup_steps: 0   # start at the literature's x0 (its transient spike at 1.7 ms is data)
  x0: [-70.0, 0.1, 0.9, 0.1]
  sigma: 1.0        # mV
  observed: [0]     # V only
  obs_stride: 1
  seed: 2026
  inputs:
    # A chaotic current: u = offset + scale * (x - mean) / sd of Lorenz63's x, so mean
    # 12 uA/cm^2 and sd 10 (range -8.1 .. 33.2 in the window, below the repetitive-firing
    # threshold 50 % of the time, negative 17 %). The measured rheobase (DC step from x0)
    # is 9.7 uA/cm^2 (9.6: a few spikes then rest; 9.7: tonic at 58 Hz): offset ~ 1.2 and
    # sd ~ 1 rheobase. time_scale 0.05 Lorenz63 units per ms: one lobe oscillation
    # (0.65 units) every ~13 ms, about one spike per current peak, and lobe switches every
    # few tens of ms that silence the neuron. Chosen over time_scale 0.01-0.05, offset
    # 6-20, scale 3-10, components x/y and seeds 0-9 (about 1,300 settings): with offset
    # 12, scale 10, time_scale 0.05 all 10 seeds give >= 6 spikes and >= 25 ms
    # sub-threshold in both windows; seed 8 has the best conditioned Fisher information
    # of the six (time_scale 0.02 / 0.05, seeds 1, 3, 8) compared.
    I_inj: {kind: lorenz63, component: x, scale: 10.0, offset: 12.0, time_scale: 0.05, seed: 8}
action:
  Rm: 1.0           # 1 / sigma^2
  # Per-component model-error weights (V, m, h, n): per-step residual sd 0.01 mV for V and
  # 1e-4 for the gates, the same fraction of each variable's range (V spans ~125 mV, the
  # gates 1): the literature's ratio 1e4 (Rf0 = 0.1 for V, 1e3 for the gates, which is
  # beta0 * Rf below). Measured at the truth (Gauss-Newton Laplace approximation of the
  # full path + parameter posterior), the largest relative parameter sd:
  #   Rf = [1e2, 1e6 x3]: 56 %   [1e3, 1e7]: 22 %   [1e4, 1e8]: 11 % (t1_h; median 2.4 %)
  #   [1e5, 1e9]: 7.5 %   [1e6, 1e10]: 5.8 %   exact model: 3.2 %
  #   [1e4, 1e6 for the gates]: 55 % -- the gates' weight matters most.
  # [1e4, 1e8] is where the gain flattens; larger makes the posterior stiffer for the
  # sampler for little gain. It also keeps the truth typical under the model-error
  # prior: the RK4 truth's own trapezoidal residual (rms 1.2e-2 mV, 6.4e-5, 2e-6, 4.4e-6)
  # costs (Rf/2) sum g^2 = 3300, 1000, 1, 5 against m/2 = 2500 expected.
  Rf: [1.0e+4, 1.0e+8, 1.0e+8, 1.0e+8]   # YAML 1.1 reads 1.0e4 as a string: the sign is needed
  measurement: gaussian
sampler:
  hmc_integrator: leapfrog  # reflected at the parameters' bounds (split rejects there; README: The integrator)
  # depi's default sampling (README: The neuron model). Measured: in the right basin this
  # kernel meets the gating and forecast targets (benchmarks/bench_nakl.py), but the
  # seeding does not find that basin: at m = 400 each annealed Gauss-Newton relaxation
  # took 157-168 s and ended in a wrong minimum; scaled to m = 5000 and this 25-rung
  # ladder, an estimated ~70 min per start (not run to completion here). The path has
  # 5001 x 4 values (12 x the Lorenz96 main job's).
  kernel: hmc
  burnin: relax
  relax_starts: 8
  beta0: 1.0e-5        # Rf0 = beta0 Rf = [0.1, 1e3, 1e3, 1e3], NAKL.md's annealing start
  relax_ladder: 25     # x 1.58 per rung from 1e-5 to 1 (the literature anneals by 1.5-2)
  relax_transitions: 50
  relax_gtol: 0.1
  relax_method: gn     # damped Gauss-Newton: L-BFGS-B crawls on this stiff action (80-150 s per relaxation at m = 400)
  hmc_warmup: 1000
  hmc_leapfrog: 8
  hmc_step: 0.2
  hmc_jitter: 0.2
  hmc_adapt_every: 20
  hmc_target_accept: 0.8
  hmc_metric_states: 20  # the mass matrix remade from 20 warm-up states: step 0.164 against 0.020 (README: The neuron model)
  hmc_param_moves: 5     # the parameters' Laplace moves: posterior sds 1.3-4 x wider than the chains without them reached, R-hat 1.07 over 2 chains (README: The Laplace moves)
  thin: 10
  end_stride: 10
  trace_stride: 10
run:
  record_sweeps: 20000
  chunks: 4
  chains: 4
  seed: 1
recording:
  enabled: true
  path_every: 20
  moments_every: 1000
figures:
  components: [0, 1, 2, 3]
