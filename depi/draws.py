"""The thinned draws as ArviZ InferenceData: ``draws.nc``, and its trace plot.

Built from the chains' recording checkpoints exactly as the convergence diagnostics read
them (:func:`depi.storage.load_chain`, then the first :func:`depi.diagnostics.common_draws`
thinned draws of every chain), so ``az.ess`` and ``az.rhat`` on the file give
``summary.json``'s figures. Groups:

``posterior``
    ``x (chain, draw, time, component)``, the path x_a(n) (``time``: model time
    t_n = t0 + n dt; ``component``: the index a, with ``component_name``), and each
    parameter by its name, ``(chain, draw)``.
``sample_stats``
    ``action`` A0 of each draw at beta = 1 and ``lp`` = -A0; ``sweep``, the draw's
    global transition index; ``acceptance_rate (chain, draw, accept_class)`` over the
    trace window holding the draw's transition; the step size (gradient kernels:
    ``step_size (chain, draw)``, eps0; Metropolis: ``step_size_x (chain, time,
    component)``, ``step_size_params (chain, parameter)``); gradient kernels also
    ``energy (chain, draw)``, the Hamiltonian H at the end of the draw's transition, and
    ``diverging (chain, draw)``, its divergence flag (:func:`depi.kernels.hmc.hmc_diverging`),
    which ``arviz.bfmi`` and ``arviz.plot_energy`` read; and ``bfmi (chain,)`` and
    ``energy_sums (chain, energy_sum)``, E-BFMI over every recorded transition from the
    kernels' running sums (summary.json's figure; ``arviz.bfmi`` on the file sees only
    the thinned draws, the same series when ``thin`` = 1).
``observed_data``
    ``y`` (NaN where unobserved) and ``mask``, ``(time, component)``.

Every group's attributes: ``fingerprint`` (JSON), ``fingerprint_sha256``,
``depi_version``, ``inference_library`` ("depi") and its version, ``experiment``,
``kernel``, ``created_at``.
"""

from __future__ import annotations

import datetime
import json
import logging
from pathlib import Path

import numpy as np

from depi import ess, plots, provenance, storage
from depi.config import ExperimentConfig
from depi.diagnostics import common_draws, ebfmi
from depi.experiment import load_data, make_problem
from depi.kernels import KERNELS
from depi.kernels.hmc import MAX_DELTA_H
from depi.problem import Problem
from depi.sampler import ChainState, Trace
from depi.twin import TwinData

__all__ = ["ACCEPT_CLASSES", "inference_data", "trace_figure", "worst_ess_path", "write_draws"]

log = logging.getLogger("depi")

#: The acceptance classes of the trace (:class:`depi.sampler.Trace`, ``accept``).
ACCEPT_CLASSES = ("observed", "unobserved", "parameters")
#: The running sums a gradient kernel keeps of the Hamiltonian (:func:`depi.diagnostics.ebfmi`).
ENERGY_SUMS = ("count", "last", "sum_sq_successive_diff", "mean", "sum_sq_about_mean")


def _window_acceptance(trace: Trace) -> np.ndarray:
    """``(ns, 3)``: for each thinned draw, the trace's acceptance over the window of
    ``trace_stride`` transitions that ends at the first trace point at or after the
    draw's transition (NaN for a draw after the chain's last trace point)."""
    i = np.searchsorted(trace.trace_sweep, trace.sample_sweep, side="left")
    out = np.full((trace.sample_sweep.size, trace.accept.shape[1]), np.nan)
    ok = i < trace.trace_sweep.size
    out[ok] = trace.accept[i[ok]]
    return out


def _attrs(cfg: ExperimentConfig, fp: dict) -> dict:
    version = provenance.depi_version()
    return {
        "fingerprint": json.dumps(provenance.canonical(fp), sort_keys=True),
        "fingerprint_sha256": provenance.digest(fp),
        "depi_version": version,
        "inference_library": "depi",
        "inference_library_version": version,
        "experiment": cfg.experiment,
        "kernel": cfg.sampler.kernel,
        "created_at": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def inference_data(cfg: ExperimentConfig, problem: Problem, data: TwinData, chains: list[tuple[ChainState, Trace]],
                   fp: dict):  # fmt: skip
    """The InferenceData of ``chains`` (per chain: the last checkpoint's state and the
    recording chunks' traces concatenated, :func:`depi.storage.load_chain`) under the
    fingerprint ``fp`` (see the module doc)."""
    import arviz as az
    import xarray as xr

    if not chains:
        raise ValueError("chains: no chains to convert")
    names = tuple(problem.model.param_names)
    taken = {"x", "chain", "draw", "time", "component", "component_name", "parameter"} & set(names)
    if taken:
        raise ValueError(f"param_names: {sorted(taken)} would clash with draws.nc's own names in ArviZ "
                         f"(parameters: {', '.join(names)})")  # fmt: skip
    counts = [t.sample_sweep.size for _, t in chains]
    if min(counts) < 1:
        raise ValueError(f"chains: no thinned draws in chain(s) {[c for c, k in enumerate(counts) if k < 1]} "
                         "(nothing recorded yet)")  # fmt: skip
    n = common_draws(counts)
    C, D = len(chains), problem.D
    path = np.stack([t.samples_path[:n] for _, t in chains])  # (C, n, m1, D)
    params = np.stack([t.samples_params[:n] for _, t in chains])  # (C, n, K)
    action = np.array([[problem.action(path[c, i], params[c, i]) for i in range(n)] for c in range(C)])
    coords = {"chain": np.arange(C), "draw": np.arange(n), "time": problem.obs.t, "component": np.arange(D),
              "component_name": ("component", list(cfg.model.model.component_names(D)))}  # fmt: skip
    thin = cfg.sampler.thin
    posterior = xr.Dataset(
        {"x": (("chain", "draw", "time", "component"), path,
               {"description": f"the path x_a(n) at model time t_n: every {thin}-th recorded transition "
                               f"(sampler.thin), the first {n} of each chain, as summary.json's diagnostics use them"}),
         **{name: (("chain", "draw"), params[:, :, k], {"description": f"parameter {name}, drawn with the path"})
            for k, name in enumerate(names)}},
        coords=coords,
    )  # fmt: skip
    kernel = KERNELS[cfg.sampler.kernel]
    kstates = [state.kernels[cfg.sampler.kernel] for state, _ in chains]
    tunings = [kernel.tuning(cfg.sampler, k) for k in kstates]  # what summary.json's kernel checks read
    stats = {
        "action": (("chain", "draw"), action, {"description": "A0 of this draw at beta = 1 (measurement + model "
                   "terms), evaluated from the stored draw; the trace stores A0 only every trace_stride transitions, "
                   "which are other transitions than the thinned draws"}),
        "lp": (("chain", "draw"), -action, {"description": "-A0: the log posterior density up to a constant"}),
        "sweep": (("chain", "draw"), np.stack([t.sample_sweep[:n] for _, t in chains]),
                  {"description": "the draw's global transition (sweep) index in its chain"}),
        "acceptance_rate": (("chain", "draw", "accept_class"),
                            np.stack([_window_acceptance(t)[:n] for _, t in chains]),
                            {"description": f"acceptance rate over the {cfg.sampler.trace_stride} transitions "
                             "(sampler.trace_stride) of the trace window holding this draw's transition, by class "
                             "(observed components, unobserved components, parameters; one joint move for "
                             "gradient kernels: the three are equal), not this transition's own accept/reject; "
                             "NaN after the chain's last trace point"}),
    }  # fmt: skip
    if tunings[0]["step"] is not None:  # a gradient kernel's one step
        eps0 = np.array([t["step"] for t in tunings])
        stats["step_size"] = (("chain", "draw"), np.repeat(eps0[:, None], n, axis=1),
                              {"description": "eps0, the leapfrog step adapted in warm-up and fixed while recording "
                               f"(per chain, broadcast over draws); each transition draws its step uniformly in "
                               f"eps0 (1 +- {cfg.sampler.hmc_jitter:g}) (sampler.hmc_jitter), not stored"})  # fmt: skip
    if tunings[0]["energy"] is not None:
        stats["energy"] = (("chain", "draw"), np.stack([t.sample_energy[:n] for _, t in chains]),
                           {"description": "the Hamiltonian H = A0 + |p|^2/2 at the end of the draw's transition (the "
                            "accepted point and momentum, or the start with its fresh momentum if rejected), as "
                            "arviz.bfmi and arviz.plot_energy read it"})  # fmt: skip
        stats["diverging"] = (("chain", "draw"), np.stack([t.sample_diverging[:n] for _, t in chains]),
                              {"description": f"the draw's transition diverged: the energy error at its trajectory's "
                               f"end above {MAX_DELTA_H:g} or not finite (then it was rejected); a trajectory that "
                               "left a parameter's bounds is rejected but not counted"})  # fmt: skip
        energies = np.stack([t["energy"] for t in tunings])
        stats["bfmi"] = (("chain",), np.array([ebfmi(e) for e in energies]),
                         {"description": "E-BFMI over every recorded transition of the chain (not only the thinned "
                          "draws), from energy_sums, as summary.json's ebfmi_per_chain; arviz.bfmi on this file "
                          f"reads energy, every {thin}-th (sampler.thin), the same series only when thin = 1"})  # fmt: skip
        stats["energy_sums"] = (("chain", "energy_sum"), energies,
                                {"description": "running sums of the Hamiltonian H = A0 + |p|^2/2 at the end of each "
                                 "recorded transition: count, last H, sum of (H_t - H_t-1)^2, mean, sum of squares "
                                 "about the mean"})  # fmt: skip
    if hasattr(kstates[0], "step_path"):  # Metropolis: one step per path value and parameter
        stats["step_size_x"] = (("chain", "time", "component"), np.stack([k.step_path for k in kstates]),
                                {"description": "each path value's proposal standard deviation, adapted in burn-in "
                                 "and fixed while recording (per chain)"})  # fmt: skip
        stats["step_size_params"] = (("chain", "parameter"), np.stack([k.step_params for k in kstates]),
                                     {"description": "each parameter's proposal standard deviation, adapted in "
                                      "burn-in and fixed while recording (per chain)"})  # fmt: skip
    all_coords = {**coords, "accept_class": list(ACCEPT_CLASSES), "parameter": list(names),
                  "energy_sum": list(ENERGY_SUMS)}  # fmt: skip
    used = {d for dims, *_ in stats.values() for d in dims}
    sample_stats = xr.Dataset(stats, coords={k: v for k, v in all_coords.items()
                                             if (v[0] if isinstance(v, tuple) else k) in used})  # fmt: skip
    observed = xr.Dataset(
        {"y": (("time", "component"), data.obs.y, {"description": "the observations (NaN where not observed)"}),
         "mask": (("time", "component"), data.obs.mask, {"description": "True where x_a(n) is observed"})},
        coords={k: coords[k] for k in ("time", "component", "component_name")},
    )  # fmt: skip
    attrs = _attrs(cfg, fp)
    for ds in (posterior, sample_stats, observed):
        ds.attrs.update(attrs)
    return az.InferenceData(posterior=posterior, sample_stats=sample_stats, observed_data=observed)


def write_draws(cfg: ExperimentConfig, twin_path: Path, checkpoints: list[list[Path]], out: Path) -> None:
    """``draws.nc`` from every chain's recording checkpoints (one list per chain, in
    sweep order), as the diagnostics read them."""
    if not checkpoints:
        raise ValueError("checkpoints: no chains given")
    data, fp = load_data(cfg, twin_path)
    problem = make_problem(cfg, data)
    chains = [storage.load_chain(paths, expect=fp)[:2] for paths in checkpoints]
    idata = inference_data(cfg, problem, data, chains, fp)
    storage.save_draws(out, idata)
    log.info("draws: %d chains x %d draws of %d path values and %d parameters -> %s (%d bytes)",
             idata.posterior.sizes["chain"], idata.posterior.sizes["draw"], (problem.m + 1) * problem.D, problem.K,
             out, out.stat().st_size)  # fmt: skip


def worst_ess_path(idata) -> tuple[int, int, float]:
    """(time index n, component a, its bulk ESS) of the path value x_a(n) with the
    smallest bulk ESS over the chains (``arviz.ess``'s number, by :mod:`depi.ess`)."""
    x = idata.posterior["x"].transpose("chain", "draw", "time", "component").values
    bulk = ess.ess_bulk(np.moveaxis(x.reshape(x.shape[0], x.shape[1], -1), 2, 0)).reshape(x.shape[2:])
    n, a = np.unravel_index(int(np.nanargmin(bulk)), bulk.shape)
    return int(n), int(a), float(bulk[n, a])


def trace_figure(cfg: ExperimentConfig, twin_path: Path, draws_path: Path, out: Path) -> None:
    """The ArviZ trace plot (PNG) of every parameter and of the worst-ESS path value."""
    _, fp = load_data(cfg, twin_path)
    idata = storage.load_draws(draws_path, expect=fp)
    n, a, ess = worst_ess_path(idata)
    post = idata.posterior
    label = f"x{a:02d}(n={n})"
    ds = post[list(cfg.model.model.param_names)].assign({label: post["x"].isel(time=n, component=a, drop=True)})
    plots.trace_png(ds, f"{cfg.experiment}: the parameters and the path value with the smallest bulk ESS, "
                        f"{label} at t = {float(post['time'][n]):g} (ESS {ess:.0f})", out)  # fmt: skip
    log.info("trace figure: %s and %s (the smallest bulk ESS of a path value, %.1f) -> %s",
             ", ".join(cfg.model.model.param_names), label, ess, out)  # fmt: skip
