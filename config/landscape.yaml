# The paper's Figure 1: the action landscape of Lorenz96 (D = 20, m = 80, dt = 0.05,
# f = 8.17) from 100 gradient-flow relaxations dX/ds = -dA0/dX per setting, for L = 6, 8
# and 10 observed components (at even n, noise sigma = 0.353), Rm = 50, Rf = 100 and 500.
# Paper reports: L = 6 is not enough (many minima of similar action); L = 8 is enough
# (other minima have much larger action than the lowest).
#   snakemake --cores 2 --configfile config/landscape.yaml
experiment: landscape
mode: landscape
model: {name: lorenz96, D: 20, bounds: {f: [0.0, 20.0]}}
twin:
  params: {f: 8.17}
  dt: 0.05
  m: 80
  m_pred: 40
  spinup_steps: 2000
  sigma: 0.353
  observed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
  obs_stride: 2
  seed: 2026
landscape:
  observed_sets:
    "6": [0, 3, 7, 10, 13, 17]           # evenly spread
    "8": [0, 3, 5, 8, 10, 13, 15, 18]    # the paper's set
    "10": [0, 2, 4, 6, 8, 10, 12, 14, 16, 18]
  Rm: 50.0
  Rf: [100.0, 500.0]
  starts: 100
  batches: 10
  method: flow
  gtol: 0.001
  seed: 7
  action_atol: 0.01
