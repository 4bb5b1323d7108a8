"""The NUTS baseline samples depi's posterior: ``benchmarks/bench_ess.py``'s JAX potential
equals depi's action and gradient on every experiment's posterior (the check run_nuts makes
before it samples, here where the problems are small), and the standard call runs to its
end and reports its leapfrog steps. jax and numpyro are in the test extra, so CI runs it."""

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

jax = pytest.importorskip("jax")
pytest.importorskip("numpyro")

import bench_ess  # noqa: E402

from depi import config  # noqa: E402
from depi.experiment import make_problem, twin_data  # noqa: E402
from depi.guard import overlaid  # noqa: E402


def problem_of(name: str, m: int | None = None):
    raw = overlaid(ROOT / "config" / "config.yaml", [ROOT / "config" / name])
    if m is not None:
        raw["twin"]["m"] = m
    cfg = config.from_dict(raw)
    data = twin_data(cfg, m_pred=0)
    return make_problem(cfg, data), data


@pytest.mark.parametrize("name, m", [("config.yaml", None), ("lorentzian.yaml", None), ("prediction.yaml", None),
                                     ("nakl.yaml", 200)])  # fmt: skip
def test_the_jax_potential_is_depis_action(name, m):
    jax.config.update("jax_enable_x64", True)
    problem, data = problem_of(name, m)
    U = bench_ess.jax_potential(problem)
    rng = np.random.default_rng(3)
    path = data.truth[: problem.m + 1] * (1 + 1e-3 * rng.standard_normal(data.truth[: problem.m + 1].shape))
    params = np.asarray(data.params, dtype=float)
    z = {"x": jax.numpy.asarray(path), "p": jax.numpy.asarray(params)}
    u, g = jax.value_and_grad(U)(z)
    a, g_path, g_params = problem.gradient(path, params)
    assert abs(float(u) - a) <= 1e-9 * abs(a), (float(u), a)
    scale = max(np.abs(g_path).max(), np.abs(g_params).max())
    np.testing.assert_allclose(np.asarray(g["x"]), g_path, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(np.asarray(g["p"]), g_params, rtol=0, atol=1e-9 * scale)
    # Outside the bounds the potential is infinite (the uniform prior's support).
    outside = {"x": z["x"], "p": jax.numpy.asarray(problem.hi + 1.0)}
    assert np.isinf(float(U(outside)))


def test_the_standard_nuts_call_runs_and_counts_its_steps():
    problem, data = problem_of("test.yaml")
    start = (data.truth[: problem.m + 1].copy(), np.asarray(data.params, dtype=float))
    r = bench_ess.run_nuts(problem, start, warmup=20, draws=20, compile_first=False)
    assert r["path"].shape == (20, problem.m + 1, problem.D) and r["params"].shape == (20, problem.K)
    assert r["leapfrog"] > r["warmup_leapfrog"] > 0
    assert np.all(np.isfinite(r["params"]))
    assert r["seconds"] > 0
