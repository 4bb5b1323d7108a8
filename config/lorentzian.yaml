# The paper's Figure 5: the main experiment's data with the Lorentzian measurement term
# 4 sum log(1 + (Rm/2)(y - x)^2), Rm = 8, Rf = 100. Paper reports: f = 8.24 +- 0.08;
# little change in the means; observed components slightly less Gaussian.
#   snakemake --cores 2 --configfile config/lorentzian.yaml
experiment: lorentzian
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
  measurement: lorentzian
figures:
  components: [0, 19]
# sampler, run, recording: as config/config.yaml (relaxation seeding + HMC).
