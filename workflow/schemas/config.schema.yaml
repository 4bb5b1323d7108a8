$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  depi experiment configuration. The defaults are those of depi.config's dataclasses
  (the paper's main experiment and protocol; tests/test_defaults.py keeps the two equal).
  config/paper-protocol.yaml writes them out; config/config.yaml samples the same
  posterior by depi's default.
type: object
additionalProperties: false
properties:
  experiment:
    type: string
    pattern: "^[A-Za-z0-9_-]+(\\.[A-Za-z0-9_-]+)*$"
    description: >
      results go to results/<experiment>/; a safe name: letters, digits, '_', '-' and
      inner dots (not '.' or '..', no leading, trailing or consecutive dots, no '/')
    default: paper
  mode:
    type: string
    default: sampling
    description: >
      sample the path integral, map the action landscape by relaxations (Figure 1), or
      sample it for each of an ensemble of twin data sets (seeds); depi.config checks the
      choices here and below (no enums in this schema to drift from the code)
  compare_with:
    type: [string, "null"]
    pattern: "^[A-Za-z0-9_-]+(\\.[A-Za-z0-9_-]+)*$"
    description: >
      an earlier experiment (results/<name>/summary.json) whose RK4 forecast error the
      summary reports beside this one's (for sampling through the prediction window)
    default: null
  model:
    type: object
    additionalProperties: false
    default: {}
    description: the model whose states and parameters are estimated
    properties:
      name: {type: string, default: lorenz96, description: a shipped model (depi.models)}
      file:
        type: [string, "null"]
        default: null
        description: >
          the user's own model file (.py, relative to the working directory; the names it
          defines are documented in depi/models/base.py); wins over name
      D: {type: integer, minimum: 1, default: 20, description: state dimension}
      bounds:
        type: [object, "null"]
        description: uniform prior support per parameter name, [low, high]; parameters not named (or null) keep the model's own
        default: null
        additionalProperties:
          type: array
          items: {type: number}
          minItems: 2
          maxItems: 2
  twin:
    type: object
    additionalProperties: false
    default: {}
    description: >
      the twin experiment: a true path from the model, observed with noise (the data,
      unless data.observations names a file)
    properties:
      params:
        type: object
        description: true parameter values by name
        additionalProperties: {type: number}
        default: {f: 8.17}
      dt: {type: number, exclusiveMinimum: 0, default: 0.05, description: time step of the grid t_n = n dt}
      m: {type: integer, minimum: 1, default: 80, description: assimilation steps (0 <= n <= m)}
      m_pred: {type: integer, minimum: 0, default: 40, description: prediction steps after t_m}
      spinup_steps: {type: integer, minimum: 0, default: 2000, description: RK4 steps from x0 before t_0 (onto the attractor)}
      sigma: {type: number, minimum: 0, default: 0.353, description: observation noise sd}
      observed:
        type: array
        items: {type: integer, minimum: 0}
        minItems: 1
        uniqueItems: true
        default: [0, 3, 5, 8, 10, 13, 15, 18]
        description: the observed components (indices 0 .. model.D - 1)
      obs_stride: {type: integer, minimum: 1, default: 2, description: observe every obs_stride-th n}
      obs_until:
        type: [integer, "null"]
        minimum: 0
        description: last n with observations (null, the default, is m); later times are sampled without data
        default: null
      seed: {type: integer, minimum: 0, default: 2026, description: "the twin's one seed: the initial state (unless x0), the noise, the inputs' generators"}
      x0:
        type: [array, "null"]
        items: {type: number}
        default: null
        description: the state the spin-up starts from (null, the default, is a seeded N(0, 1) draw)
      inputs:
        type: [object, "null"]
        default: null
        description: >
          the generator of each known input of the model, by input name (depi.inputs:
          e.g. {I_inj: {kind: lorenz63, ...}})
        additionalProperties: {type: object}
  action:
    type: object
    additionalProperties: false
    default: {}
    description: the action A0 (the posterior is exp(-A0)); its weights and measurement term
    properties:
      Rm:
        type: [number, array]
        items: {type: number, exclusiveMinimum: 0}
        exclusiveMinimum: 0
        default: 8.0
        description: measurement weight, or one per observed component (ascending index); 1/sigma^2 for Gaussian noise
      Rf:
        type: [number, array]
        items: {type: number, exclusiveMinimum: 0}
        exclusiveMinimum: 0
        default: 100.0
        description: model-error weight, or one per state component
      measurement: {type: string, default: gaussian, description: the measurement error's distribution}
  sampler:
    type: object
    additionalProperties: false
    default: {}
    description: >
      burn-in and recording kernel of every chain (depi.schedule); one HMC or MALA
      transition counts as one sweep in every count and stride
    properties:
      beta0:
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.01
        description: first beta of the annealing (Rf -> beta Rf), in burn-in paper and on the seeding relaxations' ladder
      anneal_sweeps:
        type: integer
        minimum: 0
        default: 200000
        description: "burnin paper: Metropolis sweeps over which beta grows geometrically from beta0 to 1"
      settle_sweeps:
        type: integer
        minimum: 0
        default: 100000
        description: >
          Metropolis sweeps at beta = 1 before recording: after the annealing (burnin
          paper), or after the seeding when kernel is metropolis; unused with burnin relax
          and kernel hmc or mala
      thin: {type: integer, minimum: 1, default: 500, description: keep every thin-th recorded path}
      end_stride: {type: integer, minimum: 1, default: 100, description: keep every end_stride-th end state}
      trace_stride: {type: integer, minimum: 1, default: 100, description: "trace the action, acceptance and parameters every trace_stride-th sweep"}
      adapt_every:
        type: integer
        minimum: 1
        default: 100
        description: Metropolis burn-in sweeps between adaptations of each site's step size (frozen while recording)
      adapt_gain:
        type: number
        exclusiveMinimum: 0
        default: 1.0
        description: "gain of each step-size adaptation: step *= exp(adapt_gain (acceptance - target)); Metropolis, HMC and MALA"
      target_accept:
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.4
        description: the Metropolis acceptance each site's step adapts towards during burn-in
      initial_step: {type: number, exclusiveMinimum: 0, default: 0.5, description: initial Metropolis proposal sd of every path value and parameter}
      kernel:
        type: string
        default: metropolis
        description: >
          transition kernel after burn-in (config.yaml: hmc); one of depi's kernels, which
          depi.config checks (no enum here to drift from the code's registry)
      burnin: {type: string, default: paper, description: "paper annealing, or seeding from relaxations (config.yaml: relax)"}
      relax_starts: {type: integer, minimum: 1, default: 8, description: "burnin relax: annealed relaxations per chain, from random paths; the chain starts from the lowest"}
      relax_ladder: {type: integer, minimum: 1, default: 20, description: Rf-annealing steps of each relaxation}
      relax_transitions: {type: integer, minimum: 0, default: 50, description: "HMC transitions at each step (0: L-BFGS-B at each)"}
      relax_gtol: {type: number, exclusiveMinimum: 0, default: 0.1, description: "the seeding's and the preconditioner's relaxations stop at |grad A0| < relax_gtol"}
      relax_splice: {type: integer, minimum: 0, default: 0, description: "burnin relax: also relax a path spliced from the relaxations, on each tile of relax_splice_rows rows by this many components the one with the lowest terms of A0 there; the chain starts from it if it is lower (0: off; at least D, with relax_splice_rows 0: nothing to splice)"}
      relax_splice_rows: {type: integer, minimum: 0, default: 0, description: "the splice's tiles are this many rows by relax_splice components (0: the whole window)"}
      relax_method: {type: string, default: lbfgs, description: "the seeding relaxations' method: lbfgs, or gn (damped Gauss-Newton, for stiff models)"}
      hmc_warmup:
        type: integer
        minimum: 0
        default: 1000
        description: "kernels hmc, mala, blocks: transitions at the end of burn-in that adapt the leapfrog step (not recorded)"
      hmc_leapfrog: {type: integer, minimum: 1, default: 8, description: "leapfrog steps per HMC transition, also the seeding's (MALA's own transitions: 1)"}
      hmc_step:
        type: number
        exclusiveMinimum: 0
        default: 0.2
        description: the initial leapfrog step eps0 of HMC and MALA (also of the seeding's HMC transitions)
      hmc_jitter:
        type: number
        minimum: 0
        exclusiveMaximum: 1
        default: 0.2
        description: each transition's step is drawn uniformly in eps0 (1 +- hmc_jitter)
      hmc_adapt_every: {type: integer, minimum: 1, default: 20, description: "transitions between adaptations of the leapfrog step (the seeding; the warm-up with hmc_adaptation: windows)"}
      hmc_target_accept:
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.8
        description: the acceptance the leapfrog step adapts towards
      hmc_trajectory:
        type: number
        minimum: 0
        default: 0
        description: "kernels hmc, blocks (each block's transition): the integration time of a transition; its leapfrog steps are ceil(hmc_trajectory / eps0) for the adapted step eps0, at most 1024 (config.yaml: 2.4, i.e. 12 steps of 0.2); 0: hmc_leapfrog steps"
      hmc_metric_states:
        type: integer
        minimum: 0
        default: 0
        description: "kernels hmc, mala, blocks: halfway through the warm-up the mass matrix becomes the Gauss-Newton Hessian averaged over this many states of the chain in the warm-up's second quarter (at most hmc_warmup / 4), the step adapting to it for the second half (nakl.yaml: 20); 0 (config.yaml): the Hessian at the minimum nearest the chain throughout"
      hmc_factor_drop:
        type: number
        minimum: 0
        exclusiveMaximum: 1
        default: 0
        description: "kernels hmc, mala, blocks: 0: the mass matrix's factor is the whole band; d > 0 (config.yaml: 0.01): it leaves out the band's entries between components more than s positions apart within a time row, for the smallest s with every entry left out below d of its diagonal scale, so that its solves grow as N and not N D on a model whose components couple locally (the factor of another mass matrix near the Gauss-Newton Hessian: HMC stays exact); where no such s exists (D of 20 or so) the whole band is kept (README: The mass matrix)"
      hmc_param_moves:
        type: integer
        minimum: 0
        default: 0
        description: "kernel hmc: n > 0 Laplace moves before every transition: random-walk steps of the parameters that carry the path along its conditional posterior's Gaussian approximation (damped Gauss-Newton to the path's conditional minimum, from the mass matrix's centre), exact on their own, the proposal adapted in the warm-up only (README: The neuron model); 0 (config.yaml): none. Not with a window past the last observation"
      hmc_adaptation:
        type: string
        default: windows
        description: "kernels hmc, mala, blocks (dual-averaging only): how the warm-up adapts the leapfrog step towards hmc_target_accept; dual-averaging: after every transition, Nesterov dual averaging of the log step on the acceptance probability (Stan's rule), the recording taking the averaged step, restarted where hmc_metric_states remakes the mass matrix; windows: every hmc_adapt_every transitions the step times exp(adapt_gain (rate - target)), the recording taking the last window's step (the seeding's tempered transitions always use windows)"
      hmc_integrator:
        type: string
        default: leapfrog
        description: "kernel hmc: leapfrog (the leapfrog in the mass matrix's metric), or split (the Gaussian-split integrator: the Gaussian of the mass matrix and its centre solved exactly, steps through the rest of A0 only; the step adapts to at most hmc_trajectory, which must be > 0; a trajectory leaving a parameter's bounds is rejected, not reflected; the leapfrog where the window runs past the last observation, in MALA and in the seeding; opt-in: its trajectories diverged where the leapfrog's did not, README: The integrator)"
      blocks_rows:
        type: integer
        minimum: 1
        default: 80
        description: "kernel blocks: the rows of a time block; each sweep draws the parameters given the path and then makes one HMC transition of every block given its neighbours, so the leapfrog step depends on the block's size and not the window's (README: Scaling, the time blocks)"
      blocks_offsets:
        type: integer
        minimum: 1
        default: 4
        description: "kernel blocks: how many evenly spaced shifts of the blocks' boundaries there are (at most blocks_rows); each sweep draws one, so that no boundary stays put"
  run:
    type: object
    additionalProperties: false
    default: {}
    description: how long the chains record, in how many jobs, and how many chains
    properties:
      record_sweeps: {type: integer, minimum: 1, default: 1200000, description: recorded sweeps per chain (after burn-in)}
      chunks: {type: integer, minimum: 1, maximum: 10000, default: 4, description: recording chunks per chain (resume points)}
      chains: {type: integer, minimum: 1, maximum: 100, default: 4, description: "independent chains, each its own jobs (chain directories take two digits)"}
      seed: {type: integer, minimum: 0, default: 1, description: root seed; chains get spawned seeds}
      progress_seconds:
        type: number
        exclusiveMinimum: 0
        default: 30
        description: seconds between a running sampling job's progress lines on the console (free to change)
  figures:
    type: object
    additionalProperties: false
    default: {}
    description: "the paper's Figure 2/3 layout, one figure per component (mode sampling)"
    properties:
      components:
        description: components to plot, or "all"
        default: [0, 19]
        oneOf:
          - {type: array, items: {type: integer, minimum: 0, maximum: 99}}
          - {const: all}
  recording:
    type: object
    additionalProperties: false
    default: {}
    description: rerun recordings (.rrd) of the evolving paths, one per chain
    properties:
      enabled: {type: boolean, default: true, description: write recordings/chain_CC.rrd}
      path_every: {type: integer, minimum: 1, default: 1000, description: sweeps between path snapshots}
      moments_every:
        type: integer
        minimum: 1
        default: 50000
        description: recorded sweeps between refreshes of the running mean and RMS
  landscape:
    type: object
    additionalProperties: false
    default: {}
    description: the action landscape (mode landscape), the paper's Figure 1
    properties:
      observed_sets:
        type: object
        description: observed components for each L (keys are L as strings)
        default:
          "6": [0, 3, 7, 10, 13, 17]
          "8": [0, 3, 5, 8, 10, 13, 15, 18]
          "10": [0, 2, 4, 6, 8, 10, 12, 14, 16, 18]
        additionalProperties:
          type: array
          items: {type: integer, minimum: 0}
          minItems: 1
          uniqueItems: true
      Rm: {type: number, exclusiveMinimum: 0, default: 50.0, description: measurement weight of the landscape's action}
      Rf:
        type: array
        items: {type: number, exclusiveMinimum: 0}
        minItems: 1
        default: [100.0, 500.0]
        description: model-error weights, one panel each (at most 6 significant digits, no exponent, distinct)
      starts: {type: integer, minimum: 1, default: 100, description: "random starts per (L, Rf)"}
      batches: {type: integer, minimum: 1, maximum: 999, default: 10, description: "jobs per (L, Rf)"}
      method: {type: string, default: flow, description: "relaxation by gradient flow, or L-BFGS-B"}
      gtol: {type: number, exclusiveMinimum: 0, default: 0.001, description: stop when the gradient norm is below}
      seed: {type: integer, minimum: 0, default: 7, description: seed of the random starts}
      action_atol: {type: number, exclusiveMinimum: 0, default: 0.01, description: final actions closer are one minimum}
  data:
    type: object
    additionalProperties: false
    default: {}
    description: observations from a file instead of the twin (mode sampling only)
    properties:
      observations:
        type: [string, "null"]
        default: null
        description: >
          observations (and known inputs) from a file instead of a twin: .csv, .nc or .zarr,
          relative to the working directory (formats: depi/datafile.py)
      m_pred: {type: integer, minimum: 0, default: 0, description: the file's last m_pred rows are the prediction window}
  seeds:
    type: object
    additionalProperties: false
    default: {}
    description: the seed ensemble (mode seeds)
    properties:
      count: {type: integer, minimum: 1, maximum: 999, default: 10, description: number of twin data sets}
      first: {type: integer, minimum: 0, default: 1, description: twin.seed of the first}
      reached_rmse: {type: number, exclusiveMinimum: 0, default: 0.5, description: a seed is reached below this unobserved RMSE}
