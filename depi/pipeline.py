"""The workflow's steps, one function per Snakemake rule, on plain paths.

twin -> anneal (burn-in checkpoint) -> chunk 0..N-1 (recording) -> per-chain summary ->
merge (moments over chains) -> forecast -> summarize (``moments.zarr``, ``summary.json``)
-> figures. The rules in ``workflow/rules`` only name files; everything else is here,
where tests reach it. :func:`from_snakemake` is the one entry point the rules' script
calls; nothing in depi imports Snakemake.

Every step checks what it reads against what the config asks for: the twin data
against the twin settings and the model, and every checkpoint, merged posterior,
forecast and summary against the chain fingerprint (:func:`fingerprint`), so a result
sampled under another configuration is refused by name, never merged or continued.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

from depi import provenance, recording, storage, tables
from depi.config import ExperimentConfig, from_dict
from depi.diagnostics import convergence, different_basins
from depi.forecast import forecast as run_forecast
from depi.landscape import distinct_minima, fraction_at_lowest
from depi.problem import random_start
from depi.relax import relax
from depi.models import get_model
from depi.moments import Moments, merge_all
from depi.problem import Observations, Problem
from depi.sampler import Progress, init_state, sample
from depi.twin import TwinData, make_twin

log = logging.getLogger("depi")


# Configuration-derived facts -----------------------------------------------------------------
def make_problem(cfg: ExperimentConfig, twin: TwinData) -> Problem:
    model = get_model(cfg.model.name)
    bounds = None
    if cfg.model.bounds:
        unknown = sorted(set(cfg.model.bounds) - set(model.param_names))
        if unknown:
            raise ValueError(f"model.bounds.{unknown[0]}: {model.name} has no such parameter")
        bounds = tuple(tuple(cfg.model.bounds.get(n, b)) for n, b in zip(model.param_names, model.param_bounds))
    a = cfg.action
    return Problem(model, twin.obs, Rm=a.Rm, Rf=a.Rf, measurement=a.measurement, bounds=bounds)


def chunk_bounds(cfg: ExperimentConfig) -> list[tuple[int, int]]:
    """Sweep ranges of the recording chunks 0..N-1 (the burn-in is [0, burnin))."""
    burn = cfg.sampler.burnin_sweeps
    edges = np.linspace(burn, burn + cfg.run.record_sweeps, cfg.run.chunks + 1).round().astype(int)
    return list(zip(edges[:-1].tolist(), edges[1:].tolist()))


def chain_seed(cfg: ExperimentConfig, chain: int) -> np.random.SeedSequence:
    """Chain ``chain``'s seed, spawned from the root seed (independent of how many chains)."""
    return np.random.SeedSequence(cfg.run.seed).spawn(chain + 1)[chain]


def model_fingerprint(cfg: ExperimentConfig) -> dict:
    """The model as configured, with the hash of the file that defines it."""
    model = get_model(cfg.model.name)
    return {**cfg.to_dict()["model"], "source_sha256": provenance.source_digest(
        model.module or sys.modules.get(model.component.py_func.__module__))}  # fmt: skip


def twin_fingerprint(cfg: ExperimentConfig) -> dict:
    """What the twin data depend on."""
    return {"layout": storage.LAYOUT_VERSION, "model": model_fingerprint(cfg), "twin": cfg.to_dict()["twin"]}


def fingerprint(cfg: ExperimentConfig, data_digest: str) -> dict:
    """What a chain's trajectory (and every result reduced from it) depends on: the
    model and its file, the twin settings and the data's digest, the action, the
    sampler settings, the root seed, the storage layout (not chunking, chain count,
    figures or recordings)."""
    d = cfg.to_dict()
    return {"layout": storage.LAYOUT_VERSION, "model": model_fingerprint(cfg), "twin": d["twin"],
            "data": data_digest, "action": d["action"], "sampler": d["sampler"], "seed": cfg.run.seed}  # fmt: skip


def load_data(cfg: ExperimentConfig, twin_path: Path) -> tuple[TwinData, dict]:
    """The twin data, checked against this config, and the fingerprint of what is
    sampled from them."""
    data = storage.load_twin(twin_path, expect=twin_fingerprint(cfg))
    return data, fingerprint(cfg, storage.data_digest(data.obs))


def _progress_logger(name: str):
    def report(p: Progress) -> None:
        log.info(
            "%s: sweep %d/%d (%.1f%%), %.0f sweeps/s, accept obs %.2f unobs %.2f params %.2f, beta %.4g, "
            "params %s, A0 %.1f", name, p.sweep, p.stop, 100.0 * p.sweep / p.stop, p.sweeps_per_s,
            *p.accept, p.beta, np.round(p.params, 4).tolist(), p.action,
        )  # fmt: skip

    return report


# Steps ---------------------------------------------------------------------------------------
def twin(cfg: ExperimentConfig, out: Path) -> None:
    """Generate the twin data: truth over both windows and noisy observations."""
    model = get_model(cfg.model.name)
    t = cfg.twin
    missing = sorted(set(model.param_names) - set(t.params))
    if missing:
        raise ValueError(f"twin.params.{missing[0]}: missing true value")
    params = [float(t.params[n]) for n in model.param_names]
    data = make_twin(model, cfg.model.D, params, dt=t.dt, m=t.m, m_pred=t.m_pred, spinup_steps=t.spinup_steps,
                     sigma=t.sigma, observed=t.observed, obs_stride=t.obs_stride, seed=t.seed,
                     obs_until=t.obs_until)  # fmt: skip
    storage.save_twin(out, data, model.name, model.param_names, started=time.time(),
                      fingerprint=twin_fingerprint(cfg))
    log.info("twin: D=%d m=%d (+%d predicted), %d observations -> %s", cfg.model.D, t.m, t.m_pred,
             int(data.obs.mask.sum()), out)  # fmt: skip


def _advance(cfg, twin_path, chain, previous, start, stop, out, name) -> None:
    data, fp = load_data(cfg, twin_path)
    problem = make_problem(cfg, data)
    seed_seconds = 0.0
    if previous is None:
        t_seed = time.perf_counter()
        state = init_state(problem, cfg.sampler, chain_seed(cfg, chain))  # burnin relax: the relaxations
        seed_seconds = time.perf_counter() - t_seed
    else:
        state, _, attrs = storage.load_checkpoint(previous, expect=fp)
        if attrs["info"].get("chain") != chain:
            raise ValueError(f"{previous}: belongs to chain {attrs['info'].get('chain')}, not {chain}")
    if state.sweep != start:
        raise ValueError(f"{previous}: checkpoint ends at sweep {state.sweep}, {name} starts at {start} "
                         "(were run.chunks or run.record_sweeps changed?)")  # fmt: skip
    log.info("%s: chain %d, sweeps %d..%d", name, chain, start, stop)
    rec = cfg.recording if cfg.recording.enabled else None  # what the chain's recording will show
    t0 = time.perf_counter()
    trace = sample(problem, cfg.sampler, state, stop - start, progress=_progress_logger(f"chain {chain} {name}"),
                   snapshot_every=rec.path_every if rec else 0, moments_every=rec.moments_every if rec else 0)  # fmt: skip
    seconds = time.perf_counter() - t0
    info = {"chain": chain, "step": name, "start": start, "stop": stop, "seconds": seconds,
            "seed_seconds": seed_seconds, "kernel": cfg.sampler.kernel}  # fmt: skip
    storage.save_checkpoint(out, state, trace, cfg.sampler, info, fingerprint=fp)
    log.info("%s: chain %d done in %.1f s (%.0f sweeps/s) -> %s", name, chain, seconds,
             (stop - start) / max(seconds, 1e-9), out)  # fmt: skip


def anneal(cfg: ExperimentConfig, twin_path: Path, chain: int, out: Path) -> None:
    """The burn-in: annealing beta0 -> 1, then settling at beta = 1 (step sizes adapt)."""
    _advance(cfg, twin_path, chain, None, 0, cfg.sampler.burnin_sweeps, out, "anneal")


def chunk(cfg: ExperimentConfig, twin_path: Path, chain: int, k: int, previous: Path, out: Path) -> None:
    """Recording chunk k, continuing from ``previous`` (chunk k-1, or the anneal checkpoint)."""
    start, stop = chunk_bounds(cfg)[k]
    _advance(cfg, twin_path, chain, previous, start, stop, out, f"chunk {k}")


def chain_recording(cfg: ExperimentConfig, twin_path: Path, chain: int, checkpoints: list[Path], out: Path) -> None:
    """The chain's rerun recording, built from its checkpoints (burn-in, then every
    chunk): the path snapshots, running moments and scalars they hold."""
    data, fp = load_data(cfg, twin_path)
    traces = [storage.load_checkpoint(p, expect=fp)[1] for p in checkpoints]
    if not any(t.snap_sweep.size for t in traces):
        log.warning("recording: the checkpoints of chain %d hold no path snapshots (sampled with recordings "
                    "off?); the recording has scalars only", chain)  # fmt: skip
    t0 = time.perf_counter()
    recording.write(out, experiment=cfg.experiment, chain=chain, obs=data.obs, truth=data.truth, traces=traces,
                    param_names=get_model(cfg.model.name).param_names)  # fmt: skip
    log.info("recording: %d path snapshots from %d checkpoints in %.2f s -> %s (%.1f MB)",
             sum(t.snap_sweep.size for t in traces), len(traces), time.perf_counter() - t0, out,
             out.stat().st_size / 1e6)  # fmt: skip


def _errors(mean, rms, truth, observed) -> dict:
    err = mean - truth
    return {
        "rmse_observed": float(np.sqrt(np.mean(err[:, observed] ** 2))) if observed.any() else None,
        "rmse_unobserved": float(np.sqrt(np.mean(err[:, ~observed] ** 2))) if (~observed).any() else None,
        "coverage_1sigma": float(np.mean(np.abs(err) <= rms)),
        "mean_rms": float(rms.mean()),
    }


def _param_stats(problem: Problem, mom: Moments, twin: TwinData) -> dict:
    s = (problem.m + 1) * problem.D
    out = {}
    for k, name in enumerate(problem.model.param_names):
        out[f"{name}_mean"] = float(mom.mean[s + k])
        out[f"{name}_sd"] = float(mom.rms[s + k])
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
        **_errors(mom.mean[: m1 * D].reshape(m1, D), mom.rms[: m1 * D].reshape(m1, D), data.truth[:m1],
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
        "hmc_step": float(state.kernels[cfg.sampler.kernel].step[0]) if cfg.sampler.kernel != "metropolis" else None,
        "relax_actions": np.sort(state.relax_actions).tolist(),
        "fingerprint": fp,
    }  # fmt: skip
    storage.write_json(out, summary)


def merge(cfg: ExperimentConfig, twin_path: Path, last_checkpoints: list[Path], out: Path) -> None:
    """Merge the chains' moment accumulators exactly (each chain's last checkpoint holds
    the accumulators over all its recorded sweeps)."""
    data, fp = load_data(cfg, twin_path)
    problem = make_problem(cfg, data)
    # Every chain must have been sampled under this config: one written under another
    # (an edited config, then more chains) is refused, naming its store and the keys.
    mom = merge_all([storage.load_checkpoint(p, expect=fp)[0].moments for p in last_checkpoints])
    storage.save_accumulators(out, mom, problem.m + 1, problem.D, problem.model.param_names, fingerprint=fp,
                              chains=[Path(p).parent.name for p in last_checkpoints])  # fmt: skip


def forecast(cfg: ExperimentConfig, twin_path: Path, posterior: Path, checkpoints: list[Path], out: Path) -> None:
    """RK4 forecast over the prediction window from every stored end state, and from the mean."""
    data, fp = load_data(cfg, twin_path)
    problem = make_problem(cfg, data)
    steps = data.truth.shape[0] - (problem.m + 1)
    if steps < 1:
        raise ValueError("twin.m_pred: no prediction window to forecast (m_pred = 0)")
    mom = storage.load_accumulators(posterior, expect=fp)
    s = (problem.m + 1) * problem.D
    traces = [storage.load_checkpoint(p, expect=fp)[1] for p in checkpoints]
    end_x = np.concatenate([t.end_x for t in traces])
    end_p = np.concatenate([t.end_params for t in traces])
    fc = run_forecast(problem.model, end_x, end_p, problem.dt, steps, mean_x=mom.mean[s - problem.D: s],
                      mean_params=mom.mean[s:])  # fmt: skip
    storage.save_forecast(out, fc, data.t[problem.m:], fingerprint=fp)
    log.info("forecast: %d members x %d steps -> %s", end_x.shape[0], steps, out)


def chain_diagnostics(cfg: ExperimentConfig, problem: Problem, chains: list[list[Path]], fp: dict) -> dict:
    """ESS, R-hat (arviz, on the thinned samples of every chain) and the chains' action
    levels during recording; warnings when R-hat > 1.01 or chains sit in different basins."""
    draws, action_means, action_sds, action_traces, seconds = [], [], [], [], 0.0
    for paths in chains:
        traces = []
        for p in paths:
            _, trace, attrs = storage.load_checkpoint(p, expect=fp)
            traces.append(trace)
            seconds += attrs["info"]["seconds"]
        samples = [np.concatenate([t.samples_path.reshape(t.sample_sweep.size, -1), t.samples_params], axis=1)
                   for t in traces]  # fmt: skip
        draws.append(np.concatenate(samples))
        recorded = np.concatenate([t.action[t.trace_sweep >= cfg.sampler.burnin_sweeps] for t in traces])
        action_traces.append(recorded)
        action_means.append(float(recorded.mean()) if recorded.size else np.nan)
        action_sds.append(float(recorded.std()) if recorded.size else np.nan)
    names = [f"x{a:02d}(n={n})" for n in range(problem.m + 1) for a in range(problem.D)]
    names += list(problem.model.param_names)
    out = {"action_level_per_chain": action_means, "action_sd_per_chain": action_sds, "warnings": []}
    if len(draws) < 2 or min(d.shape[0] for d in draws) < 4:
        out["warnings"].append("fewer than 2 chains or 4 thinned samples per chain: no R-hat")
        return out
    n = min(d.shape[0] for d in draws)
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
    if diag["rhat_max"] > 1.01:
        out["warnings"].append(f"R-hat {diag['rhat_max']:.3f} > 1.01 at {diag['rhat_max_where']}: "
                               "the chains disagree; do not trust these moments")  # fmt: skip
    na = min(len(a) for a in action_traces)
    apart, out["rhat_action"] = different_basins(np.stack([a[:na] for a in action_traces]))
    if apart:
        out["warnings"].append(f"chains sit at different action levels {np.round(action_means, 1).tolist()} "
                               f"(R-hat of A0 {out['rhat_action']:.3f}): they sample different basins")  # fmt: skip
    for w in out["warnings"]:
        log.warning("WARNING: %s", w)
    return out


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
              checkpoints: list[list[Path]] | None = None, diagnostics_out: Path | None = None) -> None:  # fmt: skip
    """``moments.zarr`` over both windows and ``summary.json`` (with convergence
    diagnostics when the chains' checkpoints are given; their table in
    ``diagnostics_out`` (.tsv) and beside it as .html)."""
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
        truth = data.truth[m1:]
        summary_fc = {
            "forecast_rmse_ensemble": float(np.sqrt(np.mean((fc["mean"][1:] - truth) ** 2))),
            "forecast_rmse_from_mean": float(np.sqrt(np.mean((from_mean - truth) ** 2))),
            "forecast_rms_growth": float(fc["rms"][-1].mean() / fc["rms"][0].mean()),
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
        "twin_seed": cfg.twin.seed,
        "kernel": cfg.sampler.kernel,
        "burnin": cfg.sampler.burnin,
        **_param_stats(problem, mom, data),
        **_errors(fields["mean"][window], fields["rms"][window], data.truth[window], problem.observed),
        **summary_fc,
    }
    if last < problem.m:  # sampled beyond the data: the path integral's own prediction
        err = fields["mean"][last + 1 : m1] - data.truth[last + 1 : m1]
        summary["prediction_rmse_path_integral"] = float(np.sqrt(np.mean(err**2)))
        summary["prediction_rms_growth"] = float(fields["rms"][m1 - 1].mean() / fields["rms"][last].mean())
    if cfg.compare_with:
        other = Path(summary_out).parents[1] / cfg.compare_with / "summary.json"
        if other.exists():
            o = json.loads(other.read_text())
            summary["compared_with"] = {k: o.get(k) for k in ("experiment", "forecast_rmse_ensemble",
                                                               "forecast_rmse_from_mean", "f_mean", "f_sd")}  # fmt: skip
        else:
            log.warning("compare_with: %s not found; run that experiment first for the comparison", other)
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
    log.info("summary: %s", {k: v for k, v in summary.items() if k not in ("per_chain", "fingerprint", "config")})


def figure(cfg: ExperimentConfig, twin_path: Path, moments: Path, component: int, out: Path) -> None:
    """The paper's Figure 2/3 layout for one component, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from depi.plots import component_figure

    data, fp = load_data(cfg, twin_path)
    fig = component_figure(storage.load_moments(moments, expect=fp), data, component)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


# The action landscape (Figure 1) --------------------------------------------------------------
def landscape_problem(cfg: ExperimentConfig, data: TwinData, L: int, Rf: float) -> Problem:
    """The twin's data restricted to the observed set of size L, at the landscape's Rm, Rf."""
    sets = cfg.landscape.observed_sets
    if str(L) not in sets:
        raise ValueError(f"landscape.observed_sets: no set for L = {L} (have {sorted(sets, key=int)})")
    comps = np.asarray(sets[str(L)], dtype=int)
    if comps.size != L:
        raise ValueError(f"landscape.observed_sets.{L}: has {comps.size} components, not {L}")
    missing = [int(c) for c in comps if not data.obs.mask[:, c].any()]
    if missing:
        raise ValueError(f"landscape.observed_sets.{L}: components {missing} are not in twin.observed")
    mask = np.zeros_like(data.obs.mask)
    mask[:, comps] = data.obs.mask[:, comps]
    obs = Observations(y=np.where(mask, data.obs.y, np.nan), mask=mask, dt=data.obs.dt, t0=data.obs.t0)
    model = get_model(cfg.model.name)
    return Problem(model, obs, Rm=cfg.landscape.Rm, Rf=float(Rf), measurement="gaussian",
                   bounds=make_problem(cfg, data).bounds)


def batch_starts(cfg: ExperimentConfig, batch: int) -> range:
    edges = np.linspace(0, cfg.landscape.starts, cfg.landscape.batches + 1).round().astype(int)
    return range(int(edges[batch]), int(edges[batch + 1]))


def relax_batch(cfg: ExperimentConfig, twin_path: Path, L: int, Rf: float, batch: int, out: Path) -> None:
    """Relax A0 from the random starts of one batch; start i is drawn from seed
    (landscape.seed, i), the same for every L and Rf."""
    data = storage.load_twin(twin_path, expect=twin_fingerprint(cfg))
    problem = landscape_problem(cfg, data, L, Rf)
    records = []
    for i in batch_starts(cfg, batch):
        path, params = random_start(problem, np.random.default_rng([cfg.landscape.seed, i]))
        r = relax(problem, path, params, method=cfg.landscape.method, gtol=cfg.landscape.gtol)
        records.append({"start": i, "action": r.action, "gradient_norm": r.gradient_norm,
                        "evaluations": r.evaluations, "seconds": r.seconds,
                        "params": r.params.tolist()})  # fmt: skip
        log.info("L=%d Rf=%g start %d: A0 = %.3f (|grad| %.2g, %d evaluations, %.2f s)", L, Rf, i, r.action,
                 r.gradient_norm, r.evaluations, r.seconds)  # fmt: skip
    storage.write_text(out, json.dumps({"fingerprint": landscape_fingerprint(cfg, storage.data_digest(data.obs)),
                                        "L": L, "Rf": Rf, "batch": batch, "relaxations": records}, indent=1) + "\n")


def landscape_fingerprint(cfg: ExperimentConfig, data_digest: str) -> dict:
    """What the landscape's relaxations depend on."""
    d = cfg.to_dict()
    return {"layout": storage.LAYOUT_VERSION, "model": model_fingerprint(cfg), "twin": d["twin"], "data": data_digest,
            "landscape": d["landscape"]}  # fmt: skip


def _batch_records(cfg: ExperimentConfig, path: Path, L: int, Rf: float, expect: dict) -> list[dict]:
    """The relaxations of one batch file, checked against this config and (L, Rf)."""
    batch = json.loads(Path(path).read_text())
    provenance.check(path, batch.get("fingerprint"), expect)
    if (batch["L"], float(batch["Rf"])) != (L, float(Rf)):
        raise ValueError(f"{path}: holds L = {batch['L']}, Rf = {batch['Rf']}, not L = {L}, Rf = {Rf}")
    return batch["relaxations"]


def landscape_summary(cfg: ExperimentConfig, twin_path: Path, batches: dict, out: Path, figure_out: Path) -> None:
    """``landscape.json``: per (L, Rf) the final actions, distinct minima and the fraction
    of starts at the lowest, and the fingerprint of what produced them; and the figure
    (one panel per Rf)."""
    tol = cfg.landscape.action_atol
    data = storage.load_twin(twin_path, expect=twin_fingerprint(cfg))
    fp = landscape_fingerprint(cfg, storage.data_digest(data.obs))
    records = []
    for (L, Rf), paths in sorted(batches.items()):
        runs = sorted((r for p in paths for r in _batch_records(cfg, p, L, Rf, fp)), key=lambda r: r["start"])
        actions = [r["action"] for r in runs]
        records.append({
            "L": L, "Rf": Rf, "Rm": cfg.landscape.Rm, "final_actions": actions,
            "distinct_minima": distinct_minima(actions, atol=tol),
            "fraction_at_lowest": fraction_at_lowest(actions, atol=tol),
            "lowest_action": min(actions),
            "seconds_per_relaxation": float(np.mean([r["seconds"] for r in runs])),
            "method": cfg.landscape.method,
            "fingerprint": fp,
        })  # fmt: skip
        log.info("L=%d Rf=%g: %d distinct minima, %.0f%% of starts at the lowest (%.2f)", L, Rf,
                 records[-1]["distinct_minima"], 100 * records[-1]["fraction_at_lowest"], min(actions))  # fmt: skip
    storage.write_text(out, json.dumps(records, indent=1) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from depi.plots import plot_landscape

    rfs = sorted({r["Rf"] for r in records})
    fig, axes = plt.subplots(1, len(rfs), figsize=(5.5 * len(rfs), 4), constrained_layout=True, squeeze=False)
    for ax, Rf in zip(axes[0], rfs):
        plot_landscape(ax, [r for r in records if r["Rf"] == Rf], f"Rm = {cfg.landscape.Rm:g}, Rf = {Rf:g}")
    figure_out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure_out, dpi=110)
    plt.close(fig)


# The seed ensemble -----------------------------------------------------------------------------
SEED_COLUMNS = ("seed", "reached", "action_level", "f_mean", "f_sd", "rmse_observed", "rmse_unobserved",
                "coverage_1sigma", "rhat_max", "ess_min", "cpu_seconds", "warnings")  # fmt: skip


def seeds_summary(cfg: ExperimentConfig, summaries: list[Path], out: Path, table: Path) -> None:
    """``seeds.json`` (``reached``, ``total``, ``seeds``: one record per twin data set) and
    the same as a table: ``table`` (.tsv) and beside it as .html (for the report)."""
    records = []
    for p in summaries:
        s = json.loads(Path(p).read_text())
        seed_cfg = cfg.for_seed(int(s["twin_seed"]))
        twin_store = Path(p).parent / "twin.zarr"
        data = storage.load_twin(twin_store, expect=twin_fingerprint(seed_cfg))
        provenance.check(p, s.get("fingerprint"), fingerprint(seed_cfg, storage.data_digest(data.obs)))
        levels = s.get("action_level_per_chain") or [np.nan]
        records.append({
            "seed": s["twin_seed"],
            "reached": bool(s["rmse_unobserved"] is not None and s["rmse_unobserved"] < cfg.seeds.reached_rmse),
            "action_level": float(np.mean(levels)),
            "action_level_per_chain": levels,
            **{k: s.get(k) for k in SEED_COLUMNS if k not in ("seed", "reached", "action_level", "warnings")},
            "warnings": len(s.get("warnings", [])),
            "warning_text": s.get("warnings", []),
        })  # fmt: skip
    records.sort(key=lambda r: r["seed"])
    started = min(storage.load_twin_attrs(Path(p).parent / "twin.zarr")["started"] for p in summaries)
    wall = time.time() - started
    result = {
        "experiment": cfg.experiment,
        "reached": sum(r["reached"] for r in records),
        "total": len(records),
        "reached_rmse": cfg.seeds.reached_rmse,
        "kernel": cfg.sampler.kernel,
        "burnin": cfg.sampler.burnin,
        "cpu_seconds_per_seed": float(np.mean([r["cpu_seconds"] for r in records])),
        "wall_seconds": float(wall),  # from the first twin data set to now, all seeds
        "wall_seconds_per_seed": float(wall / len(records)),
        "seeds": records,
    }
    storage.write_json(out, result)

    def cell(v):
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    rows = [SEED_COLUMNS] + [tuple(cell(r[c]) for c in SEED_COLUMNS) for r in records]
    storage.write_text(table, tables.tsv(rows))
    title = f"{cfg.experiment}: reached {result['reached']} of {result['total']} ({cfg.sampler.kernel}, burnin {cfg.sampler.burnin})"
    storage.write_text(table.with_suffix(".html"), tables.html_page(rows, title))
    log.info("seeds: reached %d of %d (unobserved RMSE < %g)", result["reached"], result["total"],
             cfg.seeds.reached_rmse)  # fmt: skip


# The Snakemake entry point ---------------------------------------------------------------------
def from_snakemake(smk) -> None:
    """Run the step named by the rule, with the rule's named inputs, outputs and log.

    Zarr stores appear in rules as their ``zarr.json`` marker (:func:`storage.marker`).
    """
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s", force=True,
                        handlers=[logging.FileHandler(smk.log[0]), logging.StreamHandler()])  # fmt: skip
    cfg = from_dict(dict(smk.config))
    i, o, w, st = smk.input, smk.output, smk.wildcards, storage.store_of
    if "seed" in w.keys():  # a member of the seed ensemble
        cfg = cfg.for_seed(int(w.seed))
    rule = smk.rule
    if rule == "twin":
        twin(cfg, st(o.twin))
    elif rule == "anneal":
        anneal(cfg, st(i.twin), int(w.chain), st(o.state))
    elif rule == "chunk":
        chunk(cfg, st(i.twin), int(w.chain), int(w.k), st(i.previous), st(o.state))
    elif rule == "chain_recording":
        chain_recording(cfg, st(i.twin), int(w.chain), [st(p) for p in i.checkpoints], Path(o.recording))
    elif rule == "chain_summary":
        chain_summary(cfg, st(i.twin), [st(p) for p in i.checkpoints], Path(o.summary))
    elif rule == "merge":
        merge(cfg, st(i.twin), [st(p) for p in i.last], st(o.posterior))
    elif rule == "forecast":
        forecast(cfg, st(i.twin), st(i.posterior), [st(p) for p in i.checkpoints], st(o.forecast))
    elif rule == "summarize":
        fc = st(i.forecast) if "forecast" in i.keys() else None
        by_chain = {}
        for p in i.checkpoints:  # .../chains/chain_CC/chunk_KKKK.zarr/zarr.json, in order
            by_chain.setdefault(st(p).parent.name, []).append(st(p))
        summarize(cfg, st(i.twin), st(i.posterior), fc, [Path(p) for p in i.chains], st(o.moments), Path(o.summary),
                  [by_chain[c] for c in sorted(by_chain)], Path(o.diagnostics))  # fmt: skip
    elif rule == "relax_batch":
        relax_batch(cfg, st(i.twin), int(w.L), float(w.Rf), int(w.b), Path(o.batch))
    elif rule == "landscape":
        grouped = {}
        for p in i.batches:  # .../landscape/L{L}_Rf{Rf}_b{b}.json
            L, Rf, _ = Path(p).stem.split("_")
            grouped.setdefault((int(L[1:]), float(Rf[2:])), []).append(p)
        landscape_summary(cfg, st(i.twin), grouped, Path(o.landscape), Path(o.figure))
    elif rule == "seeds":
        seeds_summary(cfg, [Path(p) for p in i.summaries], Path(o.seeds), Path(o.table))
    elif rule == "figure":
        figure(cfg, st(i.twin), st(i.moments), int(w.component), Path(o.figure))
    else:
        raise ValueError(f"rule: no depi step for rule {rule!r}")
