"""Running k chunks with a zarr save/load between each is bit-identical to one run."""

import numpy as np
import pytest
from conftest import random_problem

from depi import storage
from depi.kernels import banded
from depi.sampler import SamplerSettings, Trace, init_state, sample
from depi.schedule import phases

# Metropolis with the paper's burn-in; HMC after the paper's burn-in (the switch from
# Metropolis to HMC inside a chunk) and HMC seeded by relaxations.
KERNELS = [
    dict(kernel="metropolis", burnin="paper", anneal_sweeps=300, settle_sweeps=150),
    dict(kernel="hmc", burnin="paper", anneal_sweeps=200, settle_sweeps=100, hmc_warmup=150),
    dict(kernel="hmc", burnin="relax", relax_starts=2, relax_ladder=3, relax_transitions=5, hmc_warmup=450,
         hmc_leapfrog=3),
    dict(kernel="metropolis", burnin="relax", relax_starts=2, relax_ladder=3, relax_transitions=0, settle_sweeps=450),
    dict(kernel="mala", burnin="paper", anneal_sweeps=200, settle_sweeps=100, hmc_warmup=150),
    dict(kernel="mala", burnin="relax", relax_starts=2, relax_ladder=3, relax_transitions=5, hmc_warmup=450),
    # an integration time: the leapfrog count follows the step adapted across the chunks
    dict(kernel="hmc", burnin="relax", relax_starts=2, relax_ladder=3, relax_transitions=5, hmc_warmup=450,
         hmc_trajectory=0.9),
    # config.yaml's: the mass matrix remade from warm-up states (a chunk ends at one of them, 124, and where the
    # average is made, 225: depi.schedule.metric_points)
    dict(kernel="hmc", burnin="relax", relax_starts=2, relax_ladder=3, relax_transitions=5, hmc_warmup=450,
         hmc_leapfrog=3, hmc_metric_states=20),
    # the step by dual averaging (Stan's initial-step heuristic where the warm-up starts and where the mass
    # matrix is remade, 225), the recording at its averaged step
    dict(kernel="hmc", burnin="relax", relax_starts=2, relax_ladder=3, relax_transitions=5, hmc_warmup=450,
         hmc_trajectory=0.9, hmc_metric_states=20, hmc_adaptation="dual-averaging"),
    dict(kernel="mala", burnin="paper", anneal_sweeps=200, settle_sweeps=100, hmc_warmup=150,
         hmc_adaptation="dual-averaging"),
    # the Gaussian-split integrator, its centre remade with the mass matrix (at 225)
    dict(kernel="hmc", burnin="relax", relax_starts=2, relax_ladder=3, relax_transitions=5, hmc_warmup=450,
         hmc_trajectory=0.9, hmc_metric_states=20, hmc_adaptation="dual-averaging", hmc_integrator="split"),
    # two Laplace moves of the parameters before every transition, their proposal adapted across the chunks
    dict(kernel="hmc", burnin="relax", relax_starts=2, relax_ladder=3, relax_transitions=5, hmc_warmup=450,
         hmc_trajectory=0.9, hmc_metric_states=20, hmc_adaptation="dual-averaging", hmc_param_moves=2),
    # HMC in time blocks (13 rows in blocks of 4, 3 offsets), after the paper's burn-in and seeded by relaxations
    # with its Hessian remade from warm-up states
    dict(kernel="blocks", burnin="paper", anneal_sweeps=200, settle_sweeps=100, hmc_warmup=150,
         hmc_trajectory=0.9, hmc_adaptation="dual-averaging", blocks_rows=4, blocks_offsets=3),
    dict(kernel="blocks", burnin="relax", relax_starts=2, relax_ladder=3, relax_transitions=5, hmc_warmup=450,
         hmc_trajectory=0.9, hmc_metric_states=20, hmc_adaptation="dual-averaging", blocks_rows=4, blocks_offsets=3),
]


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: f"{k['kernel']}-{k['burnin']}-{k.get('relax_transitions')}"
                         + ("-T" if k.get("hmc_trajectory") else "") + ("-metric" if k.get("hmc_metric_states") else "")
                         + ("-dual" if k.get("hmc_adaptation") == "dual-averaging" else "")
                         + ("-split" if k.get("hmc_integrator") == "split" else "")
                         + ("-moves" if k.get("hmc_param_moves") else ""))
def test_chunked_run_is_bit_identical(tmp_path, kernel):
    check_chunked_run(tmp_path, kernel)


def test_chunked_run_with_a_float32_factor_is_bit_identical(tmp_path, monkeypatch):
    """A large problem's mass matrix keeps its band factor in float32
    (depi.gauss_newton.mass_matrix); here every factor does: the seeding's tempered
    transitions, the first mass matrix and the one remade from warm-up states. The
    checkpoint keeps the float32 band, and the chunked run is the whole one bit for bit."""
    monkeypatch.setattr(banded, "FLOAT32_ENTRIES", 0)
    kernel = dict(kernel="hmc", burnin="relax", relax_starts=2, relax_ladder=3, relax_transitions=5, hmc_warmup=450,
                  hmc_trajectory=0.9, hmc_metric_states=20, hmc_adaptation="dual-averaging")  # fmt: skip
    state = check_chunked_run(tmp_path, kernel)
    assert state.kernels["hmc"].band.dtype == np.float32 and state.kernels["hmc"].border.dtype == np.float64


def test_chunked_run_with_a_gapped_factor_is_bit_identical(tmp_path):
    """With hmc_factor_drop the mass matrix's factor leaves out part of its band
    (depi.gauss_newton.factor), the seeding's, the first and the remade one alike; the
    checkpoint keeps the band with its gap's zeros, and the chunked run is the whole one
    bit for bit."""
    kernel = dict(kernel="hmc", burnin="relax", relax_starts=2, relax_ladder=3, relax_transitions=5, hmc_warmup=450,
                  hmc_trajectory=0.9, hmc_metric_states=20, hmc_adaptation="dual-averaging", hmc_factor_drop=0.3)  # fmt: skip
    state = check_chunked_run(tmp_path, kernel)
    layout = banded.columns(state.kernels["hmc"].band)
    assert layout.far - layout.near > 1, (layout.near, layout.far)


def check_chunked_run(tmp_path, kernel):
    problem = random_problem("lorenz96", 8, 12, 21, measurement="lorentzian")
    cfg = SamplerSettings(adapt_every=25, thin=7, end_stride=3, trace_stride=11, hmc_adapt_every=10, **kernel)
    assert cfg.burnin_sweeps == 450
    total = 1_000
    whole = init_state(problem, cfg, 99)
    whole_trace = sample(problem, cfg, whole, total)

    state = init_state(problem, cfg, 99)
    # Chunk boundaries inside annealing, across the end of burn-in, between thinning
    # strides, trace points and adaptation windows (and at the warm-up's mass-matrix points).
    bounds = [0, 123, 124, 225, 301, 449, 450, 451, 777, total]
    if cfg.hmc_metric_states:
        from depi.schedule import metric_points

        collect, refresh = metric_points(cfg)
        assert 124 in collect and refresh == 225
    traces = []
    for k, (start, stop) in enumerate(zip(bounds[:-1], bounds[1:])):
        traces.append(sample(problem, cfg, state, stop - start))
        storage.save_checkpoint(tmp_path / f"chunk_{k}.zarr", state, traces[-1], cfg)
        state, loaded_trace, attrs = storage.load_checkpoint(tmp_path / f"chunk_{k}.zarr")
        assert attrs["sweep"] == stop and attrs["beta"] == cfg.beta(stop - 1)
        for name in vars(traces[-1]):
            np.testing.assert_array_equal(getattr(loaded_trace, name), getattr(traces[-1], name))
    chunked_trace = Trace.concat(traces)

    assert state.sweep == whole.sweep == total
    assert state.rng_state == whole.rng_state
    for name in ("path", "params", "accept_window", "relax_actions"):
        np.testing.assert_array_equal(getattr(state, name), getattr(whole, name), err_msg=name)
    # Each kernel's own state: the schedule's kernels, in order, every array equal.
    assert list(state.kernels) == list(whole.kernels) == list(dict.fromkeys(p.kernel for p in phases(cfg)))
    for kname, kstate in whole.kernels.items():
        for name, value in kstate._asdict().items():
            np.testing.assert_array_equal(getattr(state.kernels[kname], name), value, err_msg=f"{kname}.{name}")
    assert state.moments.count == whole.moments.count == total - 450
    for name in ("mean", "m2", "m3", "m4"):
        np.testing.assert_array_equal(getattr(state.moments, name), getattr(whole.moments, name), err_msg=name)
    for name in vars(whole_trace):
        np.testing.assert_array_equal(getattr(chunked_trace, name), getattr(whole_trace, name), err_msg=name)
    assert len(whole_trace.sample_sweep) == len(range(450, total, 7))
    # The recorded sweeps are the configured kernel's: a gradient kernel builds its preconditioner.
    assert (cfg.kernel == "metropolis") == (list(state.kernels) == ["metropolis"])
    if cfg.kernel != "metropolis":
        assert state.kernels[cfg.kernel].band.size > 0
    # The recorded energy and divergence flag: a gradient kernel's H beside every sample (none diverge on this
    # healthy chain), NaN and False for Metropolis, which has neither, and NaN for the block kernel, whose sweep
    # has no one Hamiltonian.
    if cfg.kernel in ("metropolis", "blocks"):
        assert np.isnan(whole_trace.sample_energy).all() and not whole_trace.sample_diverging.any()
    else:
        assert np.isfinite(whole_trace.sample_energy).all() and not whole_trace.sample_diverging.any()
        assert np.unique(whole_trace.sample_energy).size == whole_trace.sample_energy.size
    # The kernel moves: some proposals accepted after burn-in, not all.
    assert 0.05 < np.nanmean(whole_trace.accept[whole_trace.trace_sweep >= 450]) < 0.99
    return state
