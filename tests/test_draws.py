"""draws.nc: the thinned draws as ArviZ InferenceData (depi.draws).

On config/test.yaml's run (the session's one run, ``test_run``) the file is read with
arviz and checked against the chains' checkpoints read with zarr directly (draws, their
sweeps, the adapted step, the trace's acceptance windows, the per-draw energy and
divergence flag), the action of draws against the NumPy reference action
(tests/naive.py), ``az.ess`` / ``az.rhat`` on it against summary.json and ``az.bfmi``
against E-BFMI computed here from the checkpoints' energies. Tiny chains in process
cover the per-site step sizes (Metropolis), ``az.bfmi`` against summary.json's figure
when every transition is a draw (HMC, HMC with an unobserved tail, MALA), and the
divergence flag on the exactly Gaussian posterior of the linear model.
"""

import dataclasses
import hashlib
import importlib.metadata
import json
import math

import naive
import numpy as np
import pytest
import yaml
import zarr
from run_workflow import ROOT, snakemake

az = pytest.importorskip("arviz")


def _config(root):
    from depi.config import from_dict

    return from_dict(yaml.safe_load((root / "config.yaml").read_text()))


def _chunks(root, cfg, chain):
    """The chain's recording checkpoints, read with zarr (not depi), in sweep order."""
    return [zarr.open_group(root / f"chains/chain_{chain:02d}/chunk_{k:04d}.zarr", mode="r")
            for k in range(cfg.run.chunks)]  # fmt: skip


def _trace(groups, name):
    return np.concatenate([g["trace"][name][...] for g in groups])


def _window_accept(trace_sweep, accept, sweeps, stride):
    """Independently: the trace point ending the stride-window that holds each sweep
    ((s + 1) % stride == 0 at its end), and its acceptance (NaN if not traced)."""
    ends = (sweeps // stride + 1) * stride - 1
    where = {int(s): i for i, s in enumerate(trace_sweep)}
    return np.array([accept[where[int(e)]] if int(e) in where else [np.nan] * accept.shape[1] for e in ends])


@pytest.fixture(scope="module")
def run(test_run):
    root, _ = test_run
    return root, _config(root), json.loads((root / "summary.json").read_text()), az.from_netcdf(root / "draws.nc")


def test_layout_and_values_are_the_stored_draws(run):
    root, cfg, summary, idata = run
    assert set(idata.groups()) == {"posterior", "sample_stats", "observed_data"}
    post = idata.posterior
    n = math.ceil(cfg.run.record_sweeps / cfg.sampler.thin)
    m1, D = cfg.twin.m + 1, cfg.model.D
    assert summary["draws_per_chain"] == n
    assert post["x"].dims == ("chain", "draw", "time", "component")
    assert post["x"].shape == (cfg.run.chains, n, m1, D)
    assert list(post.data_vars) == ["x", "f"] and post["f"].dims == ("chain", "draw")
    twin = zarr.open_group(root / "twin.zarr", mode="r")
    np.testing.assert_allclose(post["time"].values, twin.attrs["t0"] + twin.attrs["dt"] * np.arange(m1), rtol=1e-15)
    assert post["component"].values.tolist() == list(range(D))
    burnin = zarr.open_group(root / "chains/chain_00/anneal.zarr", mode="r").attrs["sweep"]
    for c in range(cfg.run.chains):
        groups = _chunks(root, cfg, c)
        np.testing.assert_array_equal(post["x"].values[c], _trace(groups, "samples_path")[:n])
        np.testing.assert_array_equal(post["f"].values[c], _trace(groups, "samples_params")[:n, 0])
        sweeps = idata.sample_stats["sweep"].values[c]
        np.testing.assert_array_equal(sweeps, _trace(groups, "sample_sweep")[:n])
        np.testing.assert_array_equal(sweeps, burnin + cfg.sampler.thin * np.arange(n))  # every thin-th recorded
    obs = idata.observed_data
    assert obs["y"].dims == obs["mask"].dims == ("time", "component")
    np.testing.assert_array_equal(obs["y"].values, twin["y"][...])  # NaN where unobserved, on both sides
    np.testing.assert_array_equal(obs["mask"].values, twin["mask"][...])
    assert obs["mask"].dtype == bool
    for group in ("posterior", "sample_stats", "observed_data"):
        attrs = idata[group].attrs
        assert json.loads(attrs["fingerprint"]) == summary["fingerprint"], group
        assert attrs["fingerprint_sha256"] == hashlib.sha256(
            json.dumps(summary["fingerprint"], sort_keys=True).encode()).hexdigest()
        assert attrs["depi_version"] == importlib.metadata.version("depi") == attrs["inference_library_version"]
        assert attrs["inference_library"] == "depi" and attrs["kernel"] == "hmc" and attrs["experiment"] == "test"


def test_sample_stats_are_what_the_checkpoints_hold(run):
    root, cfg, summary, idata = run
    stats = idata.sample_stats
    n = stats.sizes["draw"]
    for c in range(cfg.run.chains):
        groups = _chunks(root, cfg, c)
        last = groups[-1]
        assert stats["step_size"].dims == ("chain", "draw")
        np.testing.assert_array_equal(stats["step_size"].values[c], np.full(n, last["kernel/hmc/step"][0]))
        np.testing.assert_array_equal(stats["energy_sums"].values[c], last["kernel/hmc/energy"][...])
        expected = _window_accept(_trace(groups, "trace_sweep"), _trace(groups, "accept"),
                                  stats["sweep"].values[c], cfg.sampler.trace_stride)  # fmt: skip
        acc = stats["acceptance_rate"].values[c]
        np.testing.assert_array_equal(acc, expected)
        assert np.isfinite(acc).mean() > 0.95  # only draws after the last trace point have none
        ok = np.isfinite(acc[:, 0])
        assert (acc[ok, 0] == acc[ok, 1]).all() and (acc[ok, 0] == acc[ok, 2]).all()  # HMC: one joint move
    assert stats["acceptance_rate"].coords["accept_class"].values.tolist() == ["observed", "unobserved", "parameters"]
    np.testing.assert_allclose(stats["bfmi"].values, summary["ebfmi_per_chain"], rtol=1e-12)
    # The action of a draw: tests/naive.py's A0 of that draw at beta = 1.
    y, mask = idata.observed_data["y"].values, idata.observed_data["mask"].values
    for c in range(cfg.run.chains):
        for i in (0, 1, n // 2, n - 1):
            x = idata.posterior["x"].values[c, i]
            f = idata.posterior["f"].values[c, i]
            a0 = naive.action(naive.lorenz96_F, x, [f], y, mask, cfg.action.Rm, cfg.action.Rf, cfg.twin.dt)
            assert stats["action"].values[c, i] == pytest.approx(a0, rel=1e-10)
    np.testing.assert_array_equal(stats["lp"].values, -stats["action"].values)
    # The draws sit at the action level the trace reports for the chain while recording.
    levels = stats["action"].mean("draw").values
    np.testing.assert_allclose(levels, summary["action_level_per_chain"], rtol=0.05)


def test_energy_and_divergence_flag_per_draw(run):
    """energy and diverging (chain, draw) are the checkpoints' trace arrays; az.bfmi on
    the file is E-BFMI of those energies computed here; az.plot_energy draws them."""
    import matplotlib

    matplotlib.use("Agg")
    root, cfg, summary, idata = run
    stats = idata.sample_stats
    n = stats.sizes["draw"]
    assert stats["energy"].dims == stats["diverging"].dims == ("chain", "draw")
    assert stats["energy"].dtype == np.float64 and stats["diverging"].dtype == bool
    energies = []
    for c in range(cfg.run.chains):
        groups = _chunks(root, cfg, c)
        energies.append(_trace(groups, "sample_energy")[:n])
        np.testing.assert_array_equal(stats["energy"].values[c], energies[-1])
        np.testing.assert_array_equal(stats["diverging"].values[c], _trace(groups, "sample_diverging")[:n])
    assert not stats["diverging"].values.any()  # a healthy run: its energy errors stay far below 1000
    # H = A0 + |p|^2/2 with the chain's (point, momentum) distributed as exp(-H): the kinetic part is
    # Gamma(S/2) over S = (m+1) D + K coordinates, mean S/2 (= 810.5 here, sd 28.5 per draw).
    kinetic = stats["energy"].values - stats["action"].values
    S = (cfg.twin.m + 1) * cfg.model.D + 1
    assert kinetic.min() > 0
    assert kinetic.mean() == pytest.approx(S / 2, rel=0.03)
    # E-BFMI of the thinned draws' energies: mean squared successive difference over the variance (ddof 1).
    # The two sides sum in different orders (a strided xarray view there, a contiguous array here), and the
    # variance of energies near 1,700 with sd near 40 amplifies rounding by mean^2 / var ~ 2,000: CI measured
    # 1.1e-12 relative. rtol 1e-9 still tells the formula apart (ddof 0 against 1 differs by 1 / n ~ 2e-3).
    e = np.array(energies)
    expected = (np.diff(e, axis=1) ** 2).mean(axis=1) / e.var(axis=1, ddof=1)
    np.testing.assert_allclose(az.bfmi(idata), expected, rtol=1e-9)
    # summary.json's E-BFMI is over every recorded transition; with thin = 2 the draws' one differs.
    assert cfg.sampler.thin == 2 and not np.allclose(az.bfmi(idata), summary["ebfmi_per_chain"], rtol=1e-3)
    axes = az.plot_energy(idata)
    assert len(np.atleast_1d(axes)) == 1 and len(axes.get_lines()) + len(axes.patches) > 0
    matplotlib.pyplot.close("all")


def _in_process(model, twin, sampler, action=None, chains=2, record=300):
    """A tiny experiment sampled in process (burn-in, then one recording call per chain):
    (config, problem, [(state, trace)] per chain, its InferenceData)."""
    from depi import draws, storage
    from depi.config import from_dict
    from depi.experiment import chain_seed, experiment_data, fingerprint, make_problem
    from depi.sampler import init_state, sample

    cfg = from_dict({"experiment": "tiny", "model": model, "twin": {"m_pred": 0, "spinup_steps": 200, **twin},
                     "action": action or {}, "sampler": {"end_stride": 5, "trace_stride": 10, **sampler},
                     "figures": {"components": [0]}, "run": {"record_sweeps": record, "chunks": 1, "chains": chains}})  # fmt: skip
    data = experiment_data(cfg)
    problem = make_problem(cfg, data)
    fp = fingerprint(cfg, storage.data_digest(data.obs, data.inputs))
    out = []
    for c in range(chains):
        state = init_state(problem, cfg.sampler, chain_seed(cfg, c))
        sample(problem, cfg.sampler, state, cfg.sampler.burnin_sweeps)
        out.append((state, sample(problem, cfg.sampler, state, cfg.run.record_sweeps)))
    return cfg, problem, out, draws.inference_data(cfg, problem, data, out, fp)


@pytest.mark.parametrize("kernel, obs_until", [("hmc", None), ("hmc", 7), ("mala", None)],
                         ids=["hmc", "hmc-tail", "mala"])  # fmt: skip
def test_bfmi_of_the_file_is_the_summarys_when_every_transition_is_a_draw(kernel, obs_until):
    """thin = 1: the draws' energies are every recorded transition's, so az.bfmi on the
    InferenceData equals E-BFMI from the kernels' running sums (summary.json's
    ebfmi_per_chain, depi.reduce), and the last draw's energy is the sums' last H."""
    from depi.diagnostics import ebfmi
    from depi.kernels.tail import head_rows

    twin = {"m": 10, "observed": [0, 2, 4], **({"obs_until": obs_until} if obs_until is not None else {})}
    sampler = {"kernel": kernel, "burnin": "relax", "relax_starts": 1, "relax_ladder": 2, "relax_transitions": 3,
               "hmc_warmup": 200, "hmc_leapfrog": 4, "thin": 1}  # fmt: skip
    cfg, problem, chains, idata = _in_process({"name": "lorenz96", "D": 6}, twin, sampler)
    assert (head_rows(problem.target.mask) < cfg.twin.m + 1) == (obs_until is not None)  # the tail kernel ran
    sums = [state.kernels[kernel].energy for state, _ in chains]
    assert [s[0] for s in sums] == [cfg.run.record_sweeps] * 2 == [idata.sample_stats.sizes["draw"]] * 2
    np.testing.assert_allclose(az.bfmi(idata), [ebfmi(s) for s in sums], rtol=1e-9)
    np.testing.assert_allclose(az.bfmi(idata), idata.sample_stats["bfmi"].values, rtol=1e-9)
    for c, s in enumerate(sums):
        assert idata.sample_stats["energy"].values[c, -1] == s[1]
        assert idata.sample_stats["energy"].values[c].mean() == pytest.approx(s[3], rel=1e-12)


def test_divergence_rule():
    """Divergent: a trajectory inside the bounds whose energy error exceeds 1000 or is
    not finite; a trajectory that left the bounds is not counted."""
    from depi.models import get_model

    rule = get_model("linear").kernels.hmc_diverging
    for inside, dH, expected in [(True, -3.0, False), (True, 999.0, False), (True, 1000.0, False),
                                 (True, 1000.5, True), (True, np.inf, True), (True, -np.inf, True),
                                 (True, np.nan, True), (False, 1e9, False), (False, np.nan, False)]:  # fmt: skip
        assert rule(inside, dH) is expected, (inside, dH)


# The linear model: its path posterior is exactly Gaussian and the mass matrix (its Hessian)
# whitens it to N(0, I), where the leapfrog is stable for steps below 2 and grows every mode
# by a factor 5 or more per step above 2.7.
LINEAR = ({"name": "linear", "D": 4, "bounds": {"p": [-1e4, 1e4]}},
          {"params": {"p": 1.0}, "m": 10, "observed": [0, 2], "obs_stride": 2}, {"Rm": 8.0, "Rf": 100.0})  # fmt: skip
LINEAR_SAMPLER = {"kernel": "hmc", "burnin": "relax", "relax_starts": 1, "thin": 1}


def _accepted(trace):
    """Whether each draw moved from the previous one (an accepted transition)."""
    x = trace.samples_path.reshape(trace.sample_sweep.size, -1)
    return np.any(x[1:] != x[:-1], axis=1)


def test_a_huge_step_diverges_and_is_flagged():
    model, twin, action = LINEAR
    # eps0 = 3 (drawn in 2.7 .. 3.3), 2 leapfrog steps, no warm-up to shrink it: the energy error of every
    # trajectory grows by 5^4 or more times its start energy, far above 1000; all are rejected.
    sampler = {**LINEAR_SAMPLER, "hmc_warmup": 0, "hmc_leapfrog": 2, "hmc_step": 3.0}
    _, _, chains, idata = _in_process(model, twin, sampler, action)
    assert idata.sample_stats["diverging"].values.all()
    assert not any(_accepted(t).any() for _, t in chains)
    # The same chains with a step the warm-up adapts: none diverges.
    _, _, chains, idata = _in_process(model, twin, {**LINEAR_SAMPLER, "hmc_warmup": 300, "hmc_leapfrog": 4}, action)
    assert not idata.sample_stats["diverging"].values.any()
    assert np.mean([_accepted(t).mean() for _, t in chains]) > 0.6


def test_a_bound_reflects_the_trajectory_and_is_no_divergence():
    model, twin, action = LINEAR
    # p's posterior sd is about 8 with these data; bounds of width 0.2 around the truth cut it to a thin slab, and
    # the initial step 0.5 (no warm-up) moves p across it within a leapfrog step. Trajectories are reflected at the
    # bounds (depi.kernels.hmc.reflect_drift): measured, acceptance 0.49 and 0.52 with the slab (0.84 and 0.87 with
    # the wide bounds; before the reflections every trajectory left the slab and was rejected, acceptance 0 and p
    # never moved), p stays within the slab and spreads over it (sd 0.060; uniform on it: 0.058), and neither
    # counts a divergence.
    sampler = {**LINEAR_SAMPLER, "hmc_warmup": 0, "hmc_leapfrog": 4, "hmc_step": 0.5}
    _, _, wide, idata_wide = _in_process(model, twin, sampler, action)
    tight = {**model, "bounds": {"p": [0.9, 1.1]}}
    _, _, narrow, idata_narrow = _in_process(tight, twin, sampler, action)
    assert np.mean([_accepted(t).mean() for _, t in wide]) > 0.6
    assert np.mean([_accepted(t).mean() for _, t in narrow]) > 0.3
    p = idata_narrow.posterior["p"].values
    assert 0.9 <= p.min() and p.max() <= 1.1 and p.std() > 0.02
    assert not idata_wide.sample_stats["diverging"].values.any()
    assert not idata_narrow.sample_stats["diverging"].values.any()


def _names(D, m1, params):
    return [f"x{a:02d}(n={n})" for n in range(m1) for a in range(D)] + list(params)


def test_arviz_on_the_file_reproduces_the_summary(run):
    _, cfg, summary, idata = run
    post = idata.posterior
    names = _names(cfg.model.D, cfg.twin.m + 1, ["f"])

    def flat(ds):
        return np.concatenate([ds["x"].values.ravel(), [float(ds["f"])]])

    bulk, tail, rhat = flat(az.ess(post, method="bulk")), flat(az.ess(post, method="tail")), flat(az.rhat(post))
    assert bulk.min() == pytest.approx(summary["ess_min"], rel=1e-12)
    assert names[int(np.argmin(bulk))] == summary["ess_min_where"]
    assert tail.min() == pytest.approx(summary["ess_tail_min"], rel=1e-12)
    assert names[int(np.argmin(tail))] == summary["ess_tail_min_where"]
    assert rhat.max() == pytest.approx(summary["rhat_max"], rel=1e-12)
    assert names[int(np.argmax(rhat))] == summary["rhat_max_where"]
    assert float(az.ess(post["f"].values)) == pytest.approx(summary["ess_f"], rel=1e-12)
    assert float(az.rhat(post["f"].values)) == pytest.approx(summary["rhat_f"], rel=1e-12)


def test_trace_figure_shows_the_worst_ess_path_value(run):
    from depi.draws import worst_ess_path

    root, cfg, _, idata = run
    assert (root / "figures/trace.png").stat().st_size > 10_000
    # Independently: ESS of every path value from the checkpoints' samples, read with zarr.
    n = idata.posterior.sizes["draw"]
    raw = np.stack([_trace(_chunks(root, cfg, c), "samples_path")[:n] for c in range(cfg.run.chains)])
    ess = np.array([[float(az.ess(raw[:, :, t, a])) for a in range(raw.shape[3])] for t in range(raw.shape[2])])
    t, a = np.unravel_index(int(np.argmin(ess)), ess.shape)
    assert worst_ess_path(idata)[:2] == (t, a)
    assert worst_ess_path(idata)[2] == pytest.approx(ess[t, a], rel=1e-12)
    assert f"x{a:02d}(n={t})" in (root / "logs/trace_figure.log").read_text()


def test_bad_input_is_refused_by_name(run, tmp_path):
    from depi import draws, storage
    from depi.experiment import load_data, make_problem
    from depi.provenance import ProvenanceError

    root, cfg, _, _ = run
    twin = root / "twin.zarr"
    with pytest.raises(ValueError, match="checkpoints: no chains"):
        draws.write_draws(cfg, twin, [], tmp_path / "draws.nc")
    data, fp = load_data(cfg, twin)
    problem = make_problem(cfg, data)
    chains = [storage.load_chain([root / f"chains/chain_{c:02d}/chunk_{k:04d}.zarr" for k in range(cfg.run.chunks)],
                                 expect=fp)[:2] for c in range(cfg.run.chains)]  # fmt: skip
    state, trace = chains[1]
    empty = dataclasses.replace(trace, sample_sweep=trace.sample_sweep[:0], samples_path=trace.samples_path[:0],
                                samples_params=trace.samples_params[:0])  # fmt: skip
    with pytest.raises(ValueError, match=r"chains: no thinned draws in chain\(s\) \[1\]"):
        draws.inference_data(cfg, problem, data, [chains[0], (state, empty)], fp)
    with pytest.raises(ProvenanceError, match="seed changed"):
        storage.load_draws(root / "draws.nc", expect={**fp, "seed": fp["seed"] + 1})
    cut = tmp_path / "cut.nc"
    cut.write_bytes((root / "draws.nc").read_bytes()[:100_000])
    with pytest.raises(storage.DamagedStoreError, match="cut.nc: not a readable InferenceData file"):
        storage.load_draws(cut)
    with pytest.raises(storage.IncompleteStoreError, match="no such file"):
        storage.load_draws(tmp_path / "none.nc")


def test_metropolis_draws_carry_the_per_site_steps(tmp_path):
    """A tiny Metropolis experiment sampled in process: per-site step sizes (no draw
    dimension), acceptance by class from the trace, written and read back atomically."""
    from depi import draws, storage
    from depi.config import from_dict
    from depi.experiment import chain_seed, experiment_data, fingerprint, make_problem
    from depi.sampler import init_state, sample

    cfg = from_dict({"experiment": "tiny-metropolis", "model": {"name": "lorenz96", "D": 6},
                     "twin": {"m": 10, "m_pred": 0, "observed": [0, 2, 4], "spinup_steps": 200},
                     "sampler": {"kernel": "metropolis", "burnin": "paper", "anneal_sweeps": 200,
                                 "settle_sweeps": 100, "thin": 5, "end_stride": 5, "trace_stride": 10},
                     "figures": {"components": [0]}, "run": {"record_sweeps": 200, "chunks": 1, "chains": 2}})  # fmt: skip
    data = experiment_data(cfg)
    problem = make_problem(cfg, data)
    fp = fingerprint(cfg, storage.data_digest(data.obs, data.inputs))
    chains = []
    for c in range(2):
        state = init_state(problem, cfg.sampler, chain_seed(cfg, c))
        sample(problem, cfg.sampler, state, cfg.sampler.burnin_sweeps)
        chains.append((state, sample(problem, cfg.sampler, state, cfg.run.record_sweeps)))
    out = tmp_path / "draws.nc"
    storage.save_draws(out, draws.inference_data(cfg, problem, data, chains, fp))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["draws.nc"]  # no temporary file left
    idata = storage.load_draws(out, expect=fp)
    stats = idata.sample_stats
    assert "step_size" not in stats and "bfmi" not in stats and "not_recorded" not in stats.attrs
    assert "energy" not in stats and "diverging" not in stats  # Metropolis has neither
    assert stats["step_size_x"].dims == ("chain", "time", "component")
    assert stats["step_size_params"].dims == ("chain", "parameter")
    assert stats["step_size_params"].coords["parameter"].values.tolist() == ["f"]
    for c, (state, trace) in enumerate(chains):
        kstate = state.kernels["metropolis"]
        np.testing.assert_array_equal(stats["step_size_x"].values[c], kstate.step_path)
        np.testing.assert_array_equal(stats["step_size_params"].values[c], kstate.step_params)
        np.testing.assert_array_equal(idata.posterior["x"].values[c], trace.samples_path)
        expected = _window_accept(trace.trace_sweep, trace.accept, trace.sample_sweep, cfg.sampler.trace_stride)
        np.testing.assert_array_equal(stats["acceptance_rate"].values[c], expected)
    acc = stats["acceptance_rate"].mean(("chain", "draw")).values
    assert np.all(np.isfinite(acc)) and not np.allclose(acc, acc[0])  # single-site moves: the classes differ


def test_seed_members_get_their_draws(tmp_path):
    """mode seeds: every member's draws.nc is a target of the workflow (its dry run)."""
    out = snakemake(tmp_path, "-n", "--configfile", str(ROOT / "config/test-seeds.yaml"))
    text = out.stdout + out.stderr
    for seed in (1, 2):  # config/test-seeds.yaml: seeds.count 2 from seeds.first 1
        assert f"output: results/test-seeds/seed_{seed:03d}/draws.nc" in text, text[-3000:]
    assert "trace.png" not in text  # the members' figures are not targets in mode seeds
