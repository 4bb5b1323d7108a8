"""The reduction steps: from the chains' checkpoints to the experiment's results.

Per chain its summary (chain_summary); over chains the exact merge of the moment
accumulators (merge), the RK4 forecast over the prediction window (forecast), then
``moments.zarr`` and ``summary.json`` with the convergence diagnostics and their table
(summarize), and the per-component figures (figure). Each step reads only what was
sampled under this config (:func:`depi.experiment.fingerprint`).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np

from depi import frontpage, plots, provenance, storage, tables
from depi.config import ExperimentConfig
from depi.diagnostics import (
    RHAT_MAX,
    common_draws,
    convergence,
    different_basins,
    ebfmi,
    kernel_warnings,
    move_warnings,
)
from depi.experiment import load_data, make_problem
from depi.forecast import forecast as run_forecast
from depi.kernels import KERNELS
from depi.moments import Moments, merge_all
from depi.problem import Problem
from depi.twin import TwinData

__all__ = ["chain_diagnostics", "chain_summary", "diagnostics_table", "figure", "forecast", "merge",
           "summarize"]  # fmt: skip

log = logging.getLogger("depi")


def _errors(mean, rms, truth, observed) -> dict:
    """Errors against the truth (a twin); none without one (observations from a file)."""
    if truth is None:
        return {}
    err = mean - truth
    return {
        "rmse_observed": float(np.sqrt(np.mean(err[:, observed] ** 2))) if observed.any() else None,
        "rmse_unobserved": float(np.sqrt(np.mean(err[:, ~observed] ** 2))) if (~observed).any() else None,
        "coverage_1sigma": float(np.mean(np.abs(err) <= rms)),
        "mean_rms": float(rms.mean()),
    }


def _truth(data: TwinData, start: int, stop: int):
    return None if data.truth is None else data.truth[start:stop]


def _param_stats(problem: Problem, mom: Moments, twin: TwinData) -> dict:
    s = (problem.m + 1) * problem.D
    out = {}
    for k, name in enumerate(problem.model.param_names):
        out[f"{name}_mean"] = float(mom.mean[s + k])
        out[f"{name}_sd"] = float(mom.rms[s + k])
        if twin.params is not None:
            out[f"{name}_true"] = float(twin.params[k])
    return out


def chain_summary(cfg: ExperimentConfig, twin_path: Path, checkpoints: list[Path], out: Path) -> None:
    """One chain's results (from its last checkpoint) and its action and acceptance."""
    data, fp = load_data(cfg, twin_path)
    problem = make_problem(cfg, data)
    state, trace, _ = storage.load_checkpoint(checkpoints[-1], expect=fp)
    m1, D = problem.m + 1, problem.D
    mom = state.moments
    infos = [storage.load_checkpoint_info(p, expect=fp) for p in checkpoints]
    seconds = sum(i["seconds"] for i in infos)
    burnin_seconds = sum(i["seconds"] + i.get("seed_seconds", 0.0) for i in infos if i["step"] == "anneal")
    summary = {
        **_param_stats(problem, mom, data),
        **_errors(mom.mean[: m1 * D].reshape(m1, D), mom.rms[: m1 * D].reshape(m1, D), _truth(data, 0, m1),
                  problem.observed),  # fmt: skip
        "final_action": float(trace.action[-1]) if trace.action.size else None,
        "mean_action_last_chunk": float(trace.action.mean()) if trace.action.size else None,
        "accept_last_chunk": dict(zip(("observed", "unobserved", "parameters"),
                                      np.nanmean(trace.accept, axis=0).tolist())) if trace.accept.size else None,
        "sweeps_recorded": int(mom.count),
        "seconds": seconds,
        "burnin_seconds": burnin_seconds,
        "cpu_seconds": seconds + sum(i.get("seed_seconds", 0.0) for i in infos),
        "kernel": cfg.sampler.kernel,
        "hmc_step": float(state.kernels[cfg.sampler.kernel].step[0]) if KERNELS[cfg.sampler.kernel].PRECONDITIONED
        else None,  # the gradient kernel's leapfrog step
        "relax_actions": np.sort(state.relax_actions).tolist(),
        "fingerprint": fp,
    }  # fmt: skip
    storage.write_json(out, summary)


def merge(cfg: ExperimentConfig, twin_path: Path, last_checkpoints: list[Path], chains: list[str],
          out: Path) -> None:
    """Merge the chains' moment accumulators exactly (each chain's last checkpoint holds
    the accumulators over all its recorded sweeps); ``chains``: their names, in the
    order of ``last_checkpoints``, kept with the result."""
    data, fp = load_data(cfg, twin_path)
    problem = make_problem(cfg, data)
    # Every chain must have been sampled under this config: one written under another
    # (an edited config, then more chains) is refused, naming its store and the keys.
    mom = merge_all([storage.load_checkpoint(p, expect=fp)[0].moments for p in last_checkpoints])
    storage.save_accumulators(out, mom, problem.m + 1, problem.D, problem.model.param_names, fingerprint=fp,
                              chains=chains)  # fmt: skip


def forecast(cfg: ExperimentConfig, twin_path: Path, posterior: Path, checkpoints: list[Path], out: Path) -> None:
    """RK4 forecast over the prediction window from every stored end state, and from the mean."""
    data, fp = load_data(cfg, twin_path)
    problem = make_problem(cfg, data)
    steps = data.m_pred
    if steps < 1:
        raise ValueError("m_pred: no prediction window to forecast (m_pred = 0)")
    mom = storage.load_accumulators(posterior, expect=fp)
    s = (problem.m + 1) * problem.D
    traces = [storage.load_checkpoint(p, expect=fp)[1] for p in checkpoints]
    end_x = np.concatenate([t.end_x for t in traces])
    end_p = np.concatenate([t.end_params for t in traces])
    fc = run_forecast(problem.model, end_x, end_p, problem.dt, steps, mean_x=mom.mean[s - problem.D: s],
                      mean_params=mom.mean[s:], inputs=data.inputs[problem.m:])  # fmt: skip
    storage.save_forecast(out, fc, data.t[problem.m:], fingerprint=fp)
    log.info("forecast: %d members x %d steps -> %s", end_x.shape[0], steps, out)


def chain_diagnostics(cfg: ExperimentConfig, problem: Problem, chains: list[list[Path]], fp: dict) -> dict:
    """ESS, R-hat (arviz, on the thinned samples of every chain), the chains' action
    levels during recording and the recording kernel's checks (adapted step, recorded
    acceptance, E-BFMI, divergent transitions among the kept draws:
    :func:`depi.diagnostics.kernel_warnings`); warnings when R-hat
    > 1.01, chains sit in different basins, or a kernel check fails."""
    draws, action_means, action_sds, action_traces, seconds = [], [], [], [], 0.0
    kernel = KERNELS[cfg.sampler.kernel]
    tunings, accepts, diverging = [], [], []
    for paths in chains:
        state, trace, infos = storage.load_chain(paths, expect=fp)
        seconds += sum(i["seconds"] for i in infos)
        tunings.append(kernel.tuning(cfg.sampler, state.kernels[cfg.sampler.kernel]))
        accepts.append(recorded_acceptance([trace], cfg.sampler.burnin_sweeps, tunings[-1]["target_accept"]))
        diverging.append((int(trace.sample_diverging.sum()), int(trace.sample_diverging.size)))
        draws.append(np.concatenate([trace.samples_path.reshape(trace.sample_sweep.size, -1), trace.samples_params],
                                    axis=1))  # fmt: skip
        recorded = trace.action[trace.trace_sweep >= cfg.sampler.burnin_sweeps]
        action_traces.append(recorded)
        action_means.append(float(recorded.mean()) if recorded.size else np.nan)
        action_sds.append(float(recorded.std()) if recorded.size else np.nan)
    names = [f"x{a:02d}(n={n})" for n in range(problem.m + 1) for a in range(problem.D)]
    names += list(problem.model.param_names)
    out = {"action_level_per_chain": action_means, "action_sd_per_chain": action_sds, "warnings": []}
    out["accept_recorded_per_chain"] = accepts
    out["divergent_draws_per_chain"] = [d for d, _ in diverging]
    steps = None if tunings[0]["step"] is None else [t["step"] for t in tunings]
    energies = None if tunings[0]["energy"] is None else [t["energy"] for t in tunings]
    if steps is not None:
        out["step_ratio_per_chain"] = [s / tunings[0]["initial_step"] for s in steps]
    if energies is not None:
        out["ebfmi_per_chain"] = [ebfmi(e) for e in energies]
    out["warnings"] += kernel_warnings(cfg.sampler.kernel, tunings[0]["initial_step"], tunings[0]["target_accept"],
                                       steps, accepts, energies, diverging)  # fmt: skip
    moves = [t.get("move_accept") for t in tunings]
    if any(a is not None for a in moves):
        out["param_move_accept_per_chain"] = moves
        out["warnings"] += move_warnings(moves)
    if len(draws) < 2 or min(d.shape[0] for d in draws) < 4:
        out["warnings"].append("fewer than 2 chains or 4 thinned samples per chain: no R-hat")
        for w in out["warnings"]:
            log.warning("WARNING: %s", w)
        return out
    n = common_draws(d.shape[0] for d in draws)
    diag = convergence(np.stack([d[:n] for d in draws]), names)
    K = problem.K
    out.update({k: v for k, v in diag.items() if not isinstance(v, np.ndarray)})
    out["draws_per_chain"] = int(n)
    for k, name in enumerate(problem.model.param_names):
        i = len(names) - K + k
        out[f"ess_{name}"] = float(diag["ess_bulk"][i])
        out[f"rhat_{name}"] = float(diag["rhat"][i])
        out[f"ess_per_s_{name}"] = float(diag["ess_bulk"][i] / seconds) if seconds > 0 else None
    out["ess_per_s_worst"] = float(diag["ess_min"] / seconds) if seconds > 0 else None
    if diag["rhat_max"] > RHAT_MAX:
        out["warnings"].append(f"R-hat {diag['rhat_max']:.3f} > {RHAT_MAX:g} at {diag['rhat_max_where']}: "
                               "the chains disagree; do not trust these moments")  # fmt: skip
    na = min(len(a) for a in action_traces)
    apart, out["rhat_action"] = different_basins(np.stack([a[:na] for a in action_traces]))
    if apart:
        out["warnings"].append(f"chains sit at different action levels {np.round(action_means, 1).tolist()} "
                               f"(R-hat of A0 {out['rhat_action']:.3f}): they sample different basins")  # fmt: skip
    for w in out["warnings"]:
        log.warning("WARNING: %s", w)
    return out


def recorded_acceptance(traces, record_from: int, target: float) -> float:
    """A chain's mean acceptance over its recorded trace points, of the class (observed,
    unobserved components, parameters) farthest from ``target``."""
    acc = np.concatenate([t.accept[t.trace_sweep >= record_from] for t in traces])
    if acc.size == 0:
        return float("nan")
    with np.errstate(all="ignore"):
        rates = np.array([np.nanmean(c) if np.isfinite(c).any() else np.nan for c in acc.T])
    rates = rates[np.isfinite(rates)]
    return float(rates[np.argmax(np.abs(rates - target))]) if rates.size else float("nan")


def diagnostics_table(summary: dict) -> list[tuple[str, ...]]:
    """The convergence diagnostics as table rows: the worst ESS and R-hat and where,
    warnings, then one row per chain."""
    rows = [("quantity", "value", "where")]
    for key, where in (("ess_min", "ess_min_where"), ("ess_tail_min", "ess_tail_min_where"),
                       ("rhat_max", "rhat_max_where"), ("ess_f", None), ("rhat_f", None),
                       ("ess_per_s_f", None), ("ess_per_s_worst", None)):  # fmt: skip
        if key in summary:
            v = summary[key]
            rows.append((key, f"{v:.4g}" if isinstance(v, float) else str(v), summary.get(where, "") if where else ""))
    for w in summary.get("warnings", []):
        rows.append(("WARNING", w, ""))
    rows.append(("chain", "action level (sd)", "acceptance observed / unobserved / parameters"))
    levels = summary.get("action_level_per_chain", [])
    sds = summary.get("action_sd_per_chain", [])
    for c, chain in enumerate(summary.get("per_chain", [])):
        acc = chain.get("accept_last_chunk") or {}
        level = f"{levels[c]:.1f} ({sds[c]:.1f})" if c < len(levels) else ""
        rows.append((str(c), level, " / ".join(f"{acc.get(k, float('nan')):.2f}"
                                              for k in ("observed", "unobserved", "parameters"))))  # fmt: skip
    return rows


def summarize(cfg: ExperimentConfig, twin_path: Path, posterior: Path, forecast_path: Path | None,
              chain_summaries: list[Path], moments_out: Path, summary_out: Path,
              checkpoints: list[list[Path]] | None = None, diagnostics_out: Path | None = None,
              compare_with: Path | None = None, front_page_out: Path | None = None) -> None:  # fmt: skip
    """``moments.zarr`` over both windows and ``summary.json`` (with convergence
    diagnostics when the chains' checkpoints are given, one list per chain in sweep
    order; their table in ``diagnostics_out`` (.tsv) and beside it as .html); the
    report's front page in ``front_page_out`` (:func:`depi.frontpage.front_page`).

    ``compare_with``: the ``summary.json`` of the experiment ``cfg.compare_with``, whose
    RK4 forecast errors go into ``compared_with``; None while that experiment has no
    summary (a warning, no comparison)."""
    data, fp = load_data(cfg, twin_path)
    problem = make_problem(cfg, data)
    m1, D = problem.m + 1, problem.D
    mom = storage.load_accumulators(posterior, expect=fp)
    fields = {name: getattr(mom, name)[: m1 * D].reshape(m1, D) for name in storage.MOMENT_FIELDS}
    from_mean = None
    summary_fc = {}
    if forecast_path is not None:
        fc = storage.load_forecast(forecast_path, expect=fp)
        fields = {k: np.concatenate([v, fc[k][1:]]) for k, v in fields.items()}
        from_mean = fc["from_mean"][1:]
        summary_fc = {"forecast_rms_growth": float(fc["rms"][-1].mean() / fc["rms"][0].mean())}
        if data.truth is not None:
            truth = data.truth[m1:]
            summary_fc = {
                "forecast_rmse_ensemble": float(np.sqrt(np.mean((fc["mean"][1:] - truth) ** 2))),
                "forecast_rmse_from_mean": float(np.sqrt(np.mean((from_mean - truth) ** 2))),
                **summary_fc,
            }
    params = {n: (float(mom.mean[m1 * D + k]), float(mom.rms[m1 * D + k]))
              for k, n in enumerate(problem.model.param_names)}  # fmt: skip
    # The last time with data: m, unless the sampled window runs past the data (Figure 4).
    last = int(np.nonzero(problem.obs.mask.any(axis=1))[0].max())
    chains = []
    for p in chain_summaries:
        chains.append(json.loads(Path(p).read_text()))
        provenance.check(p, chains[-1].get("fingerprint"), fp)
    storage.save_moments(moments_out, fields, data.t, m1, from_mean, params, observed_until=last, fingerprint=fp,
                         config=cfg.to_dict())  # fmt: skip
    window = slice(0, last + 1)
    summary = {
        "experiment": cfg.experiment,
        "twin_seed": cfg.twin.seed if cfg.data.observations is None else None,
        "kernel": cfg.sampler.kernel,
        "burnin": cfg.sampler.burnin,
        **_param_stats(problem, mom, data),
        **_errors(fields["mean"][window], fields["rms"][window], _truth(data, 0, last + 1), problem.observed),
        **summary_fc,
    }
    if last < problem.m and data.truth is not None:  # sampled beyond the data: the path integral's prediction
        err = fields["mean"][last + 1 : m1] - data.truth[last + 1 : m1]
        summary["prediction_rmse_path_integral"] = float(np.sqrt(np.mean(err**2)))
        summary["prediction_rms_growth"] = float(fields["rms"][m1 - 1].mean() / fields["rms"][last].mean())
    if compare_with is not None:
        o = json.loads(Path(compare_with).read_text())
        summary["compared_with"] = {k: o.get(k) for k in ("experiment", "forecast_rmse_ensemble",
                                                           "forecast_rmse_from_mean", "f_mean", "f_sd")}  # fmt: skip
    elif cfg.compare_with:
        log.warning("compare_with: experiment %r has no summary.json yet; run it first for the comparison",
                    cfg.compare_with)  # fmt: skip
    if checkpoints:
        summary.update(chain_diagnostics(cfg, problem, checkpoints, fp))
    summary.update({
        "chains": len(chains),
        "sweeps_recorded": int(mom.count),
        "sampling_seconds": float(sum(c["seconds"] for c in chains)),
        "cpu_seconds": float(sum(c["cpu_seconds"] for c in chains)),
        "wall_seconds": float(time.time() - storage.load_twin_attrs(twin_path)["started"]),
        "per_chain": [{k: v for k, v in c.items() if k != "fingerprint"} for c in chains],
        "fingerprint": fp,
        "config": cfg.to_dict(),
    })  # fmt: skip
    storage.write_json(summary_out, summary)
    if diagnostics_out is not None:
        rows = diagnostics_table(summary)
        storage.write_text(diagnostics_out, tables.tsv(rows))
        storage.write_text(diagnostics_out.with_suffix(".html"), tables.html_page(rows, f"{cfg.experiment}: convergence"))
    if front_page_out is not None:
        storage.write_text(front_page_out, frontpage.front_page(cfg, summary))
    log.info("summary: %s", {k: v for k, v in summary.items() if k not in ("per_chain", "fingerprint", "config")})



def figure(cfg: ExperimentConfig, twin_path: Path, moments: Path, component: int, out: Path) -> None:
    """The paper's Figure 2/3 layout for one component, as a PNG."""
    data, fp = load_data(cfg, twin_path)
    model = cfg.model.model  # components named by the model (V, m, ...) keep their names
    name = model.component_names(cfg.model.D)[component] if model.components is not None else None
    plots.component_png(storage.load_moments(moments, expect=fp), data, component, out, name)
