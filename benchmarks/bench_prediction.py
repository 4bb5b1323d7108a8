"""The prediction posterior (``config/prediction.yaml``, Figure 4) sampled by depi's
default kernel, checked against an independent reference: NumPyro's NUTS at its defaults
on the same posterior written in JAX in the model-error coordinates of the unobserved
tail.

depi: ``--chains`` chains, each seeded by config.yaml's relaxations (its own draws),
then config.yaml's HMC: ``--warmup`` adapting transitions and ``--record`` recorded ones,
every one kept. With the window running past the data the kernel samples the tail
t > 4 in its residuals w (``depi/kernels/tail.py``).

Reference: the density of theta = (x(0..n0), f, w) is exp(-A0(X(theta))) |dX/dtheta|,
written independently in jax.numpy: the tail rows by ``--newton`` Newton steps on the
trapezoidal equation (``jax.lax.scan`` over rows, ``jnp.linalg.solve``), the Jacobian by
``jnp.linalg.slogdet`` of I - (dt/2) dF/dx (``jax.jacfwd``). Checked once against
depi's own action and :func:`depi.kernels.tail.tail_logdet` at depi's last state.
``numpyro.infer.MCMC(NUTS(potential_fn=...))`` at its defaults (diagonal mass matrix),
one chain per seed from depi's seeded start, ``--nuts-warmup`` + ``--nuts-draws``, on
z with (head, f) = start + M z, M from the exact Hessian of the JAX potential at the
start (:func:`whitening`; a fixed linear map, so the same target). On theta itself
(``--no-whiten``) NUTS's diagonal mass matrix cannot follow the head's correlations:
measured, it ran at the maximum tree depth (1,023 steps per draw) throughout. Measured
cost: about 0.7 s per draw at about 30 steps per draw (the tail's Newton solves in a
``lax.scan`` dominate), so the reference is short; ``--save-reference`` keeps its draws
for later comparisons (``--reference-from``).

Agreement: the conditional mean and RMS of every x_a(n) and f from the two must agree
within Monte Carlo error: |difference| / sqrt(MCSE_1^2 + MCSE_2^2) below ``--z`` (4.5)
for all 2,421 values (as ``bench_ess.py``); power check: the same statistic with depi's
RMS made 5 % wider must exceed it. Also per sampler: R-hat and bulk ESS (worst value and
where), action level per chain, and for depi the kernel checks
(:func:`depi.diagnostics.kernel_warnings`). Exit status 1 if they disagree or the
power check fails. The last line is one JSON object with all of it.

    python benchmarks/bench_prediction.py [--chains 4] [--warmup 1000] [--record 5000]
        [--nuts-chains 2] [--nuts-warmup 1000] [--nuts-draws 2000] [--z 4.5]
        [--save-reference ref.npz | --reference-from ref.npz]

Needs NumPyro and JAX (``pip install -e '.[bench]'``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import arviz as az
import numpy as np

from depi import config
from depi.burnin import seed_by_relaxation
from depi.diagnostics import kernel_warnings
from depi.experiment import make_problem, twin_data
from depi.kernels import hmc
from depi.kernels.tail import head_rows
from depi.reduce import recorded_acceptance
from depi.sampler import init_state, sample

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_ess import jax_vector_field  # noqa: E402


def summary(draws):
    """draws : (chain, draw, S) -> mean, RMS, their MCSE, worst bulk ESS / R-hat and where."""
    ds = az.convert_to_dataset(draws)
    flat = draws.reshape(-1, draws.shape[-1])
    mean, sd = flat.mean(0), flat.std(0)
    infl = ((draws - mean) ** 2 - sd**2) / (2 * sd)
    ess = az.ess(ds, method="bulk")["x"].values
    rhat = az.rhat(ds)["x"].values
    return {"mean": mean, "rms": sd, "mcse_mean": az.mcse(ds, method="mean")["x"].values,
            "mcse_sd": az.mcse(az.convert_to_dataset(infl), method="mean")["x"].values, "ess": ess, "rhat": rhat}  # fmt: skip


def where(i, m1, D):
    return "f" if i >= m1 * D else f"x{i % D:02d}(n={i // D})"


def run_depi(problem, base, args):
    s = dataclasses.replace(base, burnin="paper", anneal_sweeps=0, settle_sweeps=0, hmc_warmup=args.warmup,
                            thin=1, trace_stride=10, end_stride=10)  # fmt: skip
    draws, chains, warnings, starts = [], [], [], []
    for c in range(args.chains):
        t0 = time.perf_counter()
        path, params, actions = seed_by_relaxation(problem, base, np.random.default_rng(100 + c))
        seeding = time.perf_counter() - t0
        starts.append((path.copy(), params.copy()))
        st = init_state(problem, s, c + 1)
        st.path, st.params = path, params
        t0 = time.perf_counter()
        tr = sample(problem, s, st, args.warmup + args.record)
        seconds = time.perf_counter() - t0
        rec = tr.trace_sweep >= args.warmup
        x = np.concatenate([tr.samples_path.reshape(len(tr.sample_sweep), -1), tr.samples_params], axis=1)
        draws.append(x)
        tun = hmc.tuning(s, st.kernels["hmc"])
        acc = recorded_acceptance([tr], args.warmup, s.hmc_target_accept)
        warnings += [f"chain {c}: {w}" for w in kernel_warnings("hmc", tun["initial_step"], tun["target_accept"],
                                                               [tun["step"]], [acc], [tun["energy"]])]  # fmt: skip
        chains.append({"seed_A0": float(min(actions)), "seeding_seconds": seeding, "seconds": seconds,
                       "step": tun["step"], "accept": acc, "action_mean": float(tr.action[rec].mean()),
                       "action_sd": float(tr.action[rec].std())})  # fmt: skip
        print("depi chain", c, json.dumps(chains[-1]), flush=True)
    return np.stack(draws), chains, warnings, starts


def jax_theta_potential(problem, n0, newton, unroll=1):
    """-log density of theta = (head, f, w) in jax.numpy, and the map theta -> (X, L)."""
    import jax
    import jax.numpy as jnp

    t = problem.target
    F = jax_vector_field(problem.model.name)
    D = problem.D
    y, mask = jnp.asarray(np.nan_to_num(problem.y0)), jnp.asarray(problem.obs.mask)
    Rm, wf, Rf, hdt = jnp.asarray(t.Rm), jnp.asarray(t.wf), float(t.Rf), float(t.hdt)
    u = jnp.asarray(t.u)
    lo, hi = jnp.asarray(problem.lo), jnp.asarray(problem.hi)
    eye = jnp.eye(D)

    def tail(x_n0, p, w):
        def step(x, inp):
            wn, un, un1 = inp
            rhs = x + hdt * F(x, p, un) + wn
            yv = rhs + hdt * F(x, p, un)  # explicit predictor, then Newton (unrolled)
            for _ in range(newton):
                J = jax.jacfwd(lambda z: F(z, p, un1))(yv)
                yv = yv - jnp.linalg.solve(eye - hdt * J, yv - hdt * F(yv, p, un1) - rhs)
            J = jax.jacfwd(lambda z: F(z, p, un1))(yv)
            return yv, (yv, jnp.linalg.slogdet(eye - hdt * J)[1])

        _, (rows, logdets) = jax.lax.scan(step, x_n0, (w, u[n0:-1], u[n0 + 1 :]), unroll=unroll)
        return rows, jnp.sum(logdets)

    def unpack(theta):
        head, p, w = theta["head"], theta["p"], theta["w"]
        rows, L = tail(head[-1], p, w)
        return jnp.concatenate([head, rows], axis=0), p, L

    def potential(theta):
        X, p, L = unpack(theta)
        meas = jnp.sum(jnp.where(mask, 0.5 * Rm * (y - X) ** 2, 0.0))
        Fx = F(X, p, u)
        g = X[1:] - X[:-1] - hdt * (Fx[1:] + Fx[:-1])
        a0 = meas + 0.5 * Rf * jnp.sum(wf * g**2)
        return jnp.where(jnp.all((p > lo) & (p < hi)), a0 + L, jnp.inf)

    return potential, unpack


def whitening(potential, theta, floor):
    """(M, eigenvalues) with (head, p) = v0 + M z: M = Q diag(|lambda|)^(-1/2) from the
    eigendecomposition of the exact Hessian of the JAX potential over (head, p) at the
    start ``theta`` (``jax.hessian``), the eigenvalues' magnitudes clipped below at
    ``floor`` times the largest (the start need not be a minimum of the whole potential:
    an indefinite direction keeps its scale). The tail's residuals w are left as they are:
    in them the posterior is close to independent N(0, 1/Rf) already. A fixed linear
    change of variables, so the density of z is the same target (constant Jacobian); it
    only makes NUTS's diagonal mass matrix enough. Nothing of depi's metric is used."""
    import jax
    import jax.numpy as jnp

    shape = theta["head"].shape

    def flat(v):
        return potential({"head": v[:-theta["p"].size].reshape(shape), "p": v[-theta["p"].size:], "w": theta["w"]})

    v0 = jnp.concatenate([theta["head"].ravel(), theta["p"]])
    H = np.asarray(jax.jit(jax.hessian(flat))(v0))
    lam, Q = np.linalg.eigh(0.5 * (H + H.T))
    clipped = np.maximum(np.abs(lam), floor * np.abs(lam).max())
    return Q / np.sqrt(clipped), lam


def run_reference(problem, n0, starts, args):
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpyro
    from numpyro.infer import MCMC, NUTS

    numpyro.enable_x64()
    if problem.measurement != "gaussian":
        raise SystemExit("the reference is written for the Gaussian measurement term")
    potential, unpack = jax_theta_potential(problem, n0, args.newton)
    k = problem.model.kernels
    D, K, nt = problem.D, problem.K, problem.m - n0
    draws, stats = [], []
    for c in range(args.nuts_chains):
        path, params = starts[c % len(starts)]
        w = np.empty((nt, D))
        k.tail_residuals(path, params, problem.target, n0, w)
        theta = {"head": jnp.asarray(path[: n0 + 1]), "p": jnp.asarray(params), "w": jnp.asarray(w)}
        X, _, L = unpack(theta)
        ws = k.tail_workspace(D, problem.target.reads.shape[1], K)
        L_depi = k.tail_logdet(path, params, problem.target, n0, ws)
        assert np.max(np.abs(np.asarray(X) - path)) < 1e-9, "the JAX tail does not reproduce the path"
        assert abs(float(L) - L_depi) < 1e-9 * max(1.0, abs(L_depi)), (float(L), L_depi)
        u0 = float(potential(theta))
        assert abs(u0 - (problem.action(path, params) + L_depi)) < 1e-9 * u0, u0
        to_theta, init, fn = (lambda t: t), theta, potential
        if args.whiten:
            t0 = time.perf_counter()
            M, lam = whitening(potential, theta, args.floor)
            v0, Mj = jnp.concatenate([theta["head"].ravel(), theta["p"]]), jnp.asarray(M)

            def to_theta(z, v0=v0, Mj=Mj):
                v = v0 + Mj @ z["u"]
                return {"head": v[:-K].reshape(n0 + 1, D), "p": v[-K:], "w": z["w"]}

            def fn(z, to_theta=to_theta):
                return potential(to_theta(z))

            init = {"u": jnp.zeros(v0.size), "w": theta["w"]}
            print(f"reference chain {c}: Hessian over (head, p) at the start, eigenvalues {lam.min():.3g} .. "
                  f"{lam.max():.3g} ({int((lam < 0).sum())} negative), {time.perf_counter() - t0:.1f} s",
                  flush=True)  # fmt: skip
        mcmc = MCMC(NUTS(potential_fn=fn), num_warmup=args.nuts_warmup, num_samples=args.nuts_draws,
                    num_chains=1, progress_bar=False)  # fmt: skip
        t0 = time.perf_counter()
        mcmc.run(jax.random.PRNGKey(c), init_params=init, extra_fields=("num_steps", "diverging"))
        jax.block_until_ready(mcmc.get_samples())  # run() returns before JAX has computed them
        seconds = time.perf_counter() - t0
        Xs, ps, _ = jax.jit(jax.vmap(lambda z, to_theta=to_theta: unpack(to_theta(z))))(mcmc.get_samples())
        draws.append(np.concatenate([np.asarray(Xs).reshape(args.nuts_draws, -1), np.asarray(ps)], axis=1))
        ex = mcmc.get_extra_fields()
        stats.append({"seconds": seconds, "steps_per_draw": float(np.asarray(ex["num_steps"]).mean()),
                      "divergences": int(np.asarray(ex["diverging"]).sum())})  # fmt: skip
        print("reference chain", c, json.dumps(stats[-1]), flush=True)
    return np.stack(draws), stats


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--warmup", type=int, default=1000)
    ap.add_argument("--record", type=int, default=5000)
    ap.add_argument("--nuts-chains", type=int, default=2)
    ap.add_argument("--nuts-warmup", type=int, default=1000)
    ap.add_argument("--nuts-draws", type=int, default=2000)
    ap.add_argument("--newton", type=int, default=4, help="Newton steps per tail row in the JAX reference")
    ap.add_argument("--no-whiten", dest="whiten", action="store_false",
                    help="NUTS on theta itself (its diagonal adaptation alone: tree depth 10 throughout, measured)")
    ap.add_argument("--floor", type=float, default=1e-8, help="Hessian eigenvalues clipped below floor x largest")
    ap.add_argument("--save-reference", type=Path, default=None, help="keep the reference's draws here (.npz)")
    ap.add_argument("--reference-from", type=Path, default=None,
                    help="compare with the reference draws an earlier run saved, instead of running NUTS again")
    ap.add_argument("--z", type=float, default=4.5)
    args = ap.parse_args(argv)
    cfg = config.load(ROOT / "config" / "prediction.yaml")
    problem = make_problem(cfg, twin_data(cfg, m_pred=0))
    base = config.load(ROOT / "config" / "config.yaml").sampler
    m1, D = problem.m + 1, problem.D
    n0 = head_rows(problem.target.mask) - 1
    d_depi, chains, warnings, starts = run_depi(problem, base, args)
    s_depi = summary(d_depi)
    if args.reference_from:  # an earlier run's reference draws (its own starts), with its stats
        saved = np.load(args.reference_from)
        d_ref, ref_stats = saved["draws"], json.loads(str(saved["stats"]))
    else:
        d_ref, ref_stats = run_reference(problem, n0, starts, args)
    if args.save_reference:
        np.savez(args.save_reference, draws=d_ref, stats=json.dumps(ref_stats))
    s_ref = summary(d_ref)
    z_mean = (s_depi["mean"] - s_ref["mean"]) / np.hypot(s_depi["mcse_mean"], s_ref["mcse_mean"])
    z_rms = (s_depi["rms"] - s_ref["rms"]) / np.hypot(s_depi["mcse_sd"], s_ref["mcse_sd"])
    z_wide = (1.05 * s_depi["rms"] - s_ref["rms"]) / np.hypot(s_depi["mcse_sd"], s_ref["mcse_sd"])
    agree = bool(np.abs(z_mean).max() < args.z and np.abs(z_rms).max() < args.z)
    power = bool(np.abs(z_wide).max() > args.z)
    out = {"args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}, "n0": int(n0), "depi_chains": chains, "depi_warnings": warnings,
           "reference_chains": ref_stats}  # fmt: skip
    for name, s in (("depi", s_depi), ("reference", s_ref)):
        i, j = int(s["ess"].argmin()), int(s["rhat"].argmax())
        out[name] = {"ess_min": float(s["ess"][i]), "ess_min_where": where(i, m1, D), "rhat_max": float(s["rhat"][j]),
                     "rhat_max_where": where(j, m1, D), "f_mean": float(s["mean"][-1]), "f_rms": float(s["rms"][-1])}  # fmt: skip
        print(name, json.dumps(out[name]), flush=True)
    out["agreement"] = {"max_abs_z_mean": float(np.abs(z_mean).max()), "max_abs_z_rms": float(np.abs(z_rms).max()),
                        "where_mean": where(int(np.abs(z_mean).argmax()), m1, D),
                        "where_rms": where(int(np.abs(z_rms).argmax()), m1, D), "z_limit": args.z,
                        "values": int(z_mean.size), "agree": agree,
                        "max_abs_z_rms_if_5pct_wider": float(np.abs(z_wide).max()), "power": power}  # fmt: skip
    print("agreement", json.dumps(out["agreement"]), flush=True)
    print(json.dumps(out), flush=True)
    return 0 if agree and power else 1


if __name__ == "__main__":
    raise SystemExit(main())
