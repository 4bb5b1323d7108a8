"""The neuron model (config/nakl.yaml): what the default kernel gives in the right basin,
and whether the default seeding finds that basin.

1. Seeding: ``--starts`` annealed relaxations from random starts, as the default burn-in
   makes them (``relax_method`` and ladder of the config), each one's final A0 beside the
   A0 of the minimum nearest the truth (damped Gauss-Newton from the twin's truth).
2. Sampling in the right basin: HMC preconditioned by the Gauss-Newton Hessian (the
   config's kernel settings, ``--warmup`` + ``--record`` transitions) started at that
   minimum. Reported against the issue's targets: every parameter's |mean - truth| in
   posterior sds (target <= 3), the RMSE of the gating variables m, h, n over the window
   (target < 0.05), and the RK4 forecast from the posterior mean end state with the mean
   parameters and the known stimulus, scored on spike times (V crossing 0 mV upwards)
   against the truth's over the prediction window (target: within 1 ms for >= 100 ms).
   Writes the forecast figure with ``--figure PATH`` only (the README's is
   docs/nakl_forecast.png). Not the workflow's chains: chains from a
   start the workflow cannot know. With ``--chains`` C > 1, C chains (generator seeds 2 ..
   C + 1) from that same start, one after the other, and every parameter's R-hat and bulk
   ESS over them (the figures above are the first chain's); ``--param-moves`` n sets
   ``hmc_param_moves`` (the Laplace moves, depi.kernels.laplace).

    python benchmarks/bench_nakl.py [--config config/nakl.yaml] [--m 5000] [--starts 1]
        [--warmup 500] [--record 2000] [--chains 1] [--param-moves N]
        [--figure docs/nakl_forecast.png]

The last line is one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import time
from pathlib import Path

import numpy as np

from depi.burnin import seed_by_relaxation
from depi.config import from_dict
from depi.ess import ess_bulk, rhat
from depi.experiment import make_problem, twin_data
from depi.forecast import forecast
from depi.guard import overlaid
from depi.kernels.laplace import ACCEPTED, TRIED
from depi.relax import relax
from depi.sampler import init_state, sample


def spike_times(t, V, threshold=0.0):
    up = np.flatnonzero((V[:-1] < threshold) & (V[1:] >= threshold))
    return t[up] + (threshold - V[up]) / (V[up + 1] - V[up]) * (t[up + 1] - t[up])


_RUN_CHAIN = None


def _run_chain(c):
    return _RUN_CHAIN(c)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="config/nakl.yaml")
    ap.add_argument("--m", type=int, default=None, help="window length (default: the config's)")
    ap.add_argument("--starts", type=int, default=1)
    ap.add_argument("--warmup", type=int, default=500)
    ap.add_argument("--record", type=int, default=2000)
    ap.add_argument("--figure", default=None, help="write the forecast figure here (default: none)")
    ap.add_argument("--metric-states", type=int, default=None,
                    help="hmc_metric_states (default: the config's; 0: the Hessian at the minimum throughout)")
    ap.add_argument("--chains", type=int, default=1, help="chains from the same start (R-hat over them)")
    ap.add_argument("--param-moves", type=int, default=None, help="hmc_param_moves (default: the config's)")
    ap.add_argument("--jobs", type=int, default=1, help="chains run at once (forked processes)")
    args = ap.parse_args()
    root = Path(__file__).resolve().parents[1]
    raw = overlaid(root / "config/config.yaml", [args.config])  # what snakemake --configfile runs
    if args.m is not None:
        raw["twin"]["m"] = args.m
    cfg = from_dict(raw)
    data = twin_data(cfg)
    problem = make_problem(cfg, data)
    m = problem.m
    out = {"m": m, "m_pred": data.m_pred, "sites": (m + 1) * problem.D + problem.K}

    t0 = time.perf_counter()
    near = relax(problem, data.truth[: m + 1], data.params, method="gn", gtol=0.1)
    out["nearest_minimum_A0"] = near.action
    out["nearest_minimum_seconds"] = time.perf_counter() - t0
    print(f"minimum nearest the truth: A0 = {near.action:.1f} ({out['nearest_minimum_seconds']:.1f} s)", flush=True)

    settings = dataclasses.replace(cfg.sampler, relax_starts=max(1, args.starts), hmc_warmup=args.warmup, thin=1,
                                   end_stride=10, trace_stride=1)  # fmt: skip
    if args.param_moves is not None:
        settings = dataclasses.replace(settings, hmc_param_moves=args.param_moves)
    out["hmc_param_moves"] = settings.hmc_param_moves
    if args.metric_states is not None:
        settings = dataclasses.replace(settings, hmc_metric_states=args.metric_states)
    out["hmc_trajectory"], out["hmc_metric_states"] = settings.hmc_trajectory, settings.hmc_metric_states
    if args.starts:
        t0 = time.perf_counter()
        _, _, actions = seed_by_relaxation(problem, settings, np.random.default_rng(1))
        out["seeding_A0"] = sorted(map(float, actions))
        out["seeding_seconds_per_start"] = (time.perf_counter() - t0) / args.starts
        print(f"seeding: A0 {out['seeding_A0']} ({out['seeding_seconds_per_start']:.0f} s per start)", flush=True)

    def run_chain(c):
        chain = init_state(problem, settings, 2 + c, start=(near.path, near.params))
        t0 = time.perf_counter()
        chain_trace = sample(problem, settings, chain, settings.burnin_sweeps + args.record)
        seconds = time.perf_counter() - t0
        kept = chain_trace.trace_sweep >= settings.burnin_sweeps
        tune = chain.kernels["hmc"].move_tune if "hmc" in chain.kernels else np.zeros(0)
        info = {"seconds": seconds, "acceptance": float(np.nanmean(chain_trace.accept[kept, 0])),
                "move_acceptance": float(tune[TRIED] and tune[ACCEPTED] / tune[TRIED]) if tune.size else None,
                "step": float(chain.kernels["hmc"].step[0]) if "hmc" in chain.kernels else None,
                "params": chain_trace.params[kept]}  # fmt: skip
        print(f"chain {c}: {seconds:.0f} s, acceptance {info['acceptance']:.2f}, Laplace moves' acceptance "
              f"{info['move_acceptance']}", flush=True)  # fmt: skip
        return info, chain, chain_trace

    n_chains = max(1, args.chains)
    if args.jobs > 1 and n_chains > 1:
        global _RUN_CHAIN
        _RUN_CHAIN = run_chain  # the forked workers inherit it
        with multiprocessing.get_context("fork").Pool(min(args.jobs, n_chains)) as pool:
            results = pool.map(_run_chain, range(n_chains))
    else:
        results = [run_chain(c) for c in range(n_chains)]
    chains = [info for info, _, _ in results]
    _, state, trace = results[0]
    out["sampling_seconds"] = chains[0]["seconds"]
    draws = np.stack([c.pop("params") for c in chains]).transpose(2, 0, 1)  # (K, chain, draw)
    out["chains"] = chains
    out["ess_bulk"] = dict(zip(problem.model.param_names, np.round(ess_bulk(draws), 1).tolist()))
    out["ess_bulk_min"] = float(np.nanmin(ess_bulk(draws)))
    if len(chains) > 1:
        out["rhat"] = dict(zip(problem.model.param_names, np.round(rhat(draws), 3).tolist()))
        out["rhat_max"] = float(np.nanmax(rhat(draws)))
    rec = trace.trace_sweep >= settings.burnin_sweeps
    out["acceptance"] = float(np.nanmean(trace.accept[rec, 0]))
    out["hmc_step"] = float(state.kernels["hmc"].step[0])
    T = settings.hmc_trajectory
    out["leapfrog_steps"] = int(np.ceil(T / out["hmc_step"] - 1e-9)) if T > 0 else int(settings.hmc_leapfrog)
    mom = state.moments
    s = (m + 1) * problem.D
    mean, sd = mom.mean[s:], mom.rms[s:]
    z = (mean - data.params) / sd
    out["parameters"] = {n: {"truth": float(data.params[k]), "mean": float(mean[k]), "sd": float(sd[k]),
                             "z": float(z[k])} for k, n in enumerate(problem.model.param_names)}  # fmt: skip
    out["max_abs_z"] = float(np.abs(z).max())
    path_mean = mom.mean[:s].reshape(m + 1, problem.D)
    out["gating_rmse"] = {n: float(np.sqrt(np.mean((path_mean[:, a] - data.truth[: m + 1, a]) ** 2)))
                          for a, n in enumerate(("V", "m", "h", "n")) if a > 0}  # fmt: skip

    fc = forecast(problem.model, path_mean[-1][None], mean[None], problem.dt, data.m_pred,
                  inputs=data.inputs[m:])  # fmt: skip
    t_pred = data.t[m:]
    true_spikes = spike_times(t_pred, data.truth[m:, 0])
    fc_spikes = spike_times(t_pred, fc.from_mean[:, 0])
    matched = []
    for ts in true_spikes:
        nearest = fc_spikes[np.argmin(np.abs(fc_spikes - ts))] if fc_spikes.size else np.nan
        matched.append(float(nearest - ts))
    within = np.abs(np.array(matched)) <= 1.0
    first_miss = true_spikes[~within][0] if (~within).any() else t_pred[-1]
    out["forecast_spikes_true"] = true_spikes.round(2).tolist()
    out["forecast_spikes_predicted"] = fc_spikes.round(2).tolist()
    out["forecast_spike_errors_ms"] = np.round(matched, 3).tolist()
    out["forecast_ms_within_1ms"] = float(first_miss - t_pred[0])
    out["spike_count_true_predicted"] = [int(true_spikes.size), int(fc_spikes.size)]
    print(json.dumps({k: v for k, v in out.items() if k != "parameters"}, indent=1), flush=True)

    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(11, 3.6), constrained_layout=True)
        window = slice(max(0, m - 1000), m + 1)
        ax.plot(data.t[window], path_mean[window.start :, 0], color="tab:green", lw=2, label="conditional mean")
        ax.plot(t_pred, fc.from_mean[:, 0], color="tab:red", lw=2, label="RK4 forecast (mean state, mean parameters)")
        ax.plot(data.t[window], data.truth[window, 0], color="black", lw=0.8, ls="--", label="truth")
        ax.plot(t_pred, data.truth[m:, 0], color="black", lw=0.8, ls="--")
        ax.axvline(data.t[m], color="grey", ls="--")
        ax.set_xlabel("t (ms)")
        ax.set_ylabel("V (mV)")
        ax.set_title(f"NaKL: voltage forecast after the window (m = {m}); spikes within 1 ms for "
                     f"{out['forecast_ms_within_1ms']:.0f} ms")  # fmt: skip
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.0, 1.0))
        Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.figure, dpi=110)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
