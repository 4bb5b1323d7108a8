"""The NaKL model (depi/models/nakl.py): its vector field against the equations of
shared NAKL.md, its exact gradient against finite differences and the complex step, and
the twin of config/nakl.yaml: the chosen stimulus makes the neuron spike and rest."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from depi import inputs
from depi.models import nakl

ROOT = Path(__file__).resolve().parents[1]
NAMES = list(nakl.PARAMETERS)
TRUE = np.array([nakl.TRUE_PARAMS[k] for k in NAMES])
READS = nakl.reads(4)
EPS = np.finfo(float).eps


def naive_F(x, p, I):
    """F(x, p) written out from NAKL.md, with named parameters (the reference)."""
    q = dict(zip(NAMES, p))
    V, m, h, n = x
    dV = (I + q["g_Na"] * m**3 * h * (q["E_Na"] - V) + q["g_K"] * n**4 * (q["E_K"] - V)
          + q["g_L"] * (q["E_L"] - V)) / q["C"]  # fmt: skip
    out = [dV]
    for z, value in zip("mhn", (m, h, n)):
        s = np.tanh((V - q[f"V_{z}"]) / q[f"dV_{z}"])
        z_inf = 0.5 * (1.0 + s)
        tau = q[f"t0_{z}"] + q[f"t1_{z}"] * (1.0 - s * s)
        out.append((z_inf - value) / tau)
    return np.array(out)


def term_scale(x, p, I, b):
    """The sum of |terms| of F_b: the size that rounding errors in F_b scale with."""
    q = dict(zip(NAMES, p))
    V, m, h, n = x
    if b == 0:
        return (abs(I) + abs(q["g_Na"] * m**3 * h * (q["E_Na"] - V)) + abs(q["g_K"] * n**4 * (q["E_K"] - V))
                + abs(q["g_L"] * (q["E_L"] - V))) / q["C"]  # fmt: skip
    z = "mhn"[b - 1]
    s = np.tanh((V - q[f"V_{z}"]) / q[f"dV_{z}"])
    return (0.5 * (1.0 + s) + x[b]) / (q[f"t0_{z}"] + q[f"t1_{z}"] * (1.0 - s * s))


def random_points(count, seed):
    """Physiological points: parameters uniform in the default bounds, V in [-90, 50] mV,
    gates in (0, 1), I in [-20, 40] uA/cm^2."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        p = np.array([rng.uniform(*nakl.PARAMETERS[k]) for k in NAMES])
        x = np.array([rng.uniform(-90.0, 50.0), *rng.uniform(0.001, 0.999, 3)])
        yield x, p, rng.uniform(-20.0, 40.0)


def exact_grad(x, p, I, b):
    """component_grad into buffers pre-filled with NaN (it must write every entry)."""
    dx = np.full(READS.shape[1], np.nan)
    dp = np.full(len(NAMES), np.nan)
    nakl.component_grad(x, p, np.array([I]), b, READS, dx, dp)
    return dx, dp


def test_module_names():
    assert nakl.NAME == "nakl"
    assert nakl.INPUTS == ("I_inj",)
    assert nakl.COMPONENTS == ("V", "m", "h", "n")
    assert nakl.MIN_D == nakl.MAX_D == 4
    assert NAMES == ["C", "g_Na", "E_Na", "g_K", "E_K", "g_L", "E_L", "V_m", "dV_m", "t0_m", "t1_m",
                     "V_h", "dV_h", "t0_h", "t1_h", "V_n", "dV_n", "t0_n", "t1_n"]  # fmt: skip
    assert list(nakl.TRUE_PARAMS) == NAMES
    assert nakl.X0 == (-70.0, 0.1, 0.9, 0.1)


def test_bounds_hold_the_truth_and_keep_the_model_sane():
    for k, (lo, hi) in nakl.PARAMETERS.items():
        assert lo < nakl.TRUE_PARAMS[k] < hi, k
    for z in "mhn":
        assert nakl.PARAMETERS[f"t0_{z}"][0] >= 0.01 and nakl.PARAMETERS[f"t1_{z}"][0] > 0.0
        lo, hi = nakl.PARAMETERS[f"dV_{z}"]
        assert (hi <= -5.0) if z == "h" else (lo >= 5.0)
    assert nakl.PARAMETERS["C"][0] > 0.0 and nakl.PARAMETERS["g_L"][0] > 0.0


def test_reads():
    table = nakl.reads(4)
    assert table.dtype == np.int64
    np.testing.assert_array_equal(table, [[0, 1, 2, 3], [0, 1, 1, 1], [0, 2, 2, 2], [0, 3, 3, 3]])
    with pytest.raises(ValueError, match="D: nakl has exactly 4 components"):
        nakl.reads(5)


def test_component_matches_the_equations():
    for x, p, I in random_points(50, seed=1):
        F = np.array([nakl.component(x, p, np.array([I]), b, READS) for b in range(4)])
        np.testing.assert_allclose(F, naive_F(x, p, I), rtol=1e-12, atol=1e-12)


def test_gating_at_the_midpoint_and_far_away():
    p = TRUE.copy()
    for b, z in enumerate("mhn", start=1):
        Vz, dVz = nakl.TRUE_PARAMS[f"V_{z}"], nakl.TRUE_PARAMS[f"dV_{z}"]
        t0, t1 = nakl.TRUE_PARAMS[f"t0_{z}"], nakl.TRUE_PARAMS[f"t1_{z}"]
        x = np.array([Vz, 0.5, 0.5, 0.5])
        # z_inf(V_z) = 1/2: no drift at z = 1/2
        assert nakl.component(x, p, np.array([0.0]), b, READS) == 0.0
        x[b] = 0.0  # tau(V_z) = t0 + t1: dz/dt = (1/2 - 0) / (t0 + t1)
        assert nakl.component(x, p, np.array([0.0]), b, READS) == pytest.approx(0.5 / (t0 + t1), rel=1e-14)
        # 20 widths above V_z: z_inf = 1 (0 for h, dV_h < 0) and tau = t0, to rounding
        x[0] = Vz + 20.0 * abs(dVz)
        x[b] = 0.25
        z_inf = 0.0 if dVz < 0 else 1.0
        assert nakl.component(x, p, np.array([0.0]), b, READS) == pytest.approx((z_inf - 0.25) / t0, rel=1e-12)


def test_voltage_equation_at_rest_and_with_a_current():
    # No Na or K conductance (m = n = 0) at V = E_L: only the injected current moves V.
    x = np.array([nakl.TRUE_PARAMS["E_L"], 0.0, 0.7, 0.0])
    p = TRUE.copy()
    p[0] = 2.0  # C
    assert nakl.component(x, p, np.array([0.0]), 0, READS) == 0.0
    assert nakl.component(x, p, np.array([7.0]), 0, READS) == pytest.approx(3.5, rel=1e-15)


def test_gradient_matches_central_differences():
    # Steps h = 1e-6 max(1, |v|). Truncation error h^2 |F'''| / 6 is below 1e-10 relative
    # (the shortest length scales in F are the widths |dV| >= 5 mV and t0 >= 0.01 ms);
    # rounding error is ~ eps * (sum of |terms| of F_b) / h ~ 1e-10 of that sum per unit
    # of v. The tolerance, 1e-6 of |exact| + sum/max(1, |v|), leaves a factor ~100 above
    # the worst error measured at 200 random points (9.5e-9), far below any real mistake.
    checked = 0
    for x, p, I in random_points(60, seed=2):
        u = np.array([I])
        for b in range(4):
            dx, dp = exact_grad(x, p, I, b)
            terms = term_scale(x, p, I, b)
            for r in range(READS.shape[1]):
                if b > 0 and r >= 2:
                    continue  # padding, see test_padded_entries_are_zero
                a = READS[b, r]
                h = 1e-6 * max(1.0, abs(x[a]))
                xp, xm = x.copy(), x.copy()
                xp[a] += h
                xm[a] -= h
                fd = (nakl.component(xp, p, u, b, READS) - nakl.component(xm, p, u, b, READS)) / (2 * h)
                tol = 1e-6 * (abs(dx[r]) + terms / max(1.0, abs(x[a])))
                assert abs(fd - dx[r]) <= tol, (b, r, x, p, fd, dx[r])
                checked += 1
            for k in range(len(NAMES)):
                h = 1e-6 * max(1.0, abs(p[k]))
                pp, pm = p.copy(), p.copy()
                pp[k] += h
                pm[k] -= h
                fd = (nakl.component(x, pp, u, b, READS) - nakl.component(x, pm, u, b, READS)) / (2 * h)
                tol = 1e-6 * (abs(dp[k]) + terms / max(1.0, abs(p[k])))
                assert abs(fd - dp[k]) <= tol, (b, NAMES[k], x, p, fd, dp[k])
                checked += 1
    assert checked == 60 * (4 + 3 * 2 + 4 * 19)


def test_gradient_matches_the_complex_step():
    # Im F(v + i h) / h with h = 1e-30 is the derivative to rounding (no cancellation),
    # an independent exact check of every entry; F is analytic in all its arguments.
    component = nakl.component.py_func
    for x, p, I in random_points(30, seed=3):
        u = np.array([I], dtype=complex)
        for b in range(4):
            dx, dp = exact_grad(x, p, I, b)
            terms = term_scale(x, p, I, b)
            for r in range(2 if b > 0 else 4):
                xc = x.astype(complex)
                xc[READS[b, r]] += 1e-30j
                cs = component(xc, p.astype(complex), u, b, READS).imag / 1e-30
                assert abs(cs - dx[r]) <= 1e-12 * (abs(dx[r]) + terms), (b, r, cs, dx[r])
            for k in range(len(NAMES)):
                pc = p.astype(complex)
                pc[k] += 1e-30j
                cs = component(x.astype(complex), pc, u, b, READS).imag / 1e-30
                assert abs(cs - dp[k]) <= 1e-12 * (abs(dp[k]) + terms / max(1.0, abs(p[k]))), (b, NAMES[k])


def test_padded_entries_are_zero_and_unused_parameters_untouched():
    for x, p, I in random_points(10, seed=4):
        dx, dp = exact_grad(x, p, I, 0)
        assert np.all(dp[7:] == 0.0) and np.all(np.isfinite(dx)) and np.all(dp[:7] != 0.0)
        for b in (1, 2, 3):
            dx, dp = exact_grad(x, p, I, b)
            assert dx[2] == 0.0 and dx[3] == 0.0
            used = np.zeros(len(NAMES), dtype=bool)
            used[7 + 4 * (b - 1) : 11 + 4 * (b - 1)] = True
            assert np.all(dp[~used] == 0.0) and np.all(dp[used] != 0.0)


def rk4(x0, p, u, dt):
    """The twin's RK4, written out: u at the half step is the mean of the grid values."""
    def F(x, ui):
        uu = np.array([ui])
        return np.array([nakl.component(x, p, uu, b, READS) for b in range(4)])

    X = np.empty((u.size, 4))
    X[0] = x0
    for i in range(u.size - 1):
        x, half = X[i], 0.5 * (u[i] + u[i + 1])
        k1 = F(x, u[i])
        k2 = F(x + 0.5 * dt * k1, half)
        k3 = F(x + 0.5 * dt * k2, half)
        k4 = F(x + dt * k3, u[i + 1])
        X[i + 1] = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return X


def spike_times(V, dt):
    """Upward crossings of 0 mV, linearly interpolated."""
    i = np.flatnonzero((V[:-1] < 0.0) & (V[1:] >= 0.0))
    return (i + V[i] / (V[i] - V[i + 1])) * dt


def longest_silences(times, lo, hi, gap):
    """Total length of the stretches of [lo, hi] without a spike longer than ``gap``."""
    g = np.diff(np.concatenate(([lo], times[(times > lo) & (times < hi)], [hi])))
    return g[g > gap].sum()


@pytest.fixture(scope="module")
def twin():
    cfg = yaml.safe_load((ROOT / "config" / "nakl.yaml").read_text())["twin"]
    dt, m, m_pred = cfg["dt"], cfg["m"], cfg["m_pred"]
    p = np.array([cfg["params"][k] for k in NAMES])
    t = dt * np.arange(m + m_pred + 1)
    u = inputs.generate(cfg["inputs"]["I_inj"], t, "I_inj")
    return cfg, p, u, rk4(np.array(cfg["x0"]), p, u, dt)


def test_config_twin_is_the_reference_setup(twin):
    cfg, p, _, _ = twin
    np.testing.assert_array_equal(p, TRUE)
    assert tuple(cfg["x0"]) == nakl.X0 and cfg["dt"] == 0.02 and cfg["m"] == 5000 and cfg["m_pred"] == 5000


def test_twin_spikes_and_rests_in_the_window_and_the_forecast(twin):
    cfg, _, _, X = twin
    dt, end = cfg["dt"], cfg["dt"] * cfg["m"]
    assert np.all(np.isfinite(X))
    assert X[:, 1:].min() >= 0.0 and X[:, 1:].max() <= 1.0
    V = X[:, 0]
    assert -85.0 < V.min() and V.max() < 55.0
    times = spike_times(V, dt)
    window, forecast = times[times < end], times[times >= end]
    assert len(window) >= 6 and len(forecast) >= 5, times
    # every spike peaks above 0 mV by a margin (not a graze of the threshold)
    for s in times:
        i = int(s / dt)
        assert V[i : i + 100].max() > 30.0
    # and the neuron also rests: sub-threshold stretches longer than 15 ms in both windows
    assert longest_silences(window, 0.0, end, 15.0) >= 25.0
    assert longest_silences(forecast, end, 2 * end, 15.0) >= 25.0
    assert np.mean(V[: cfg["m"] + 1] < -50.0) > 0.5


def test_twin_spike_times_are_converged_at_dt(twin):
    # The forecast is scored on spike times: at dt = 0.02 they must already be those of
    # the continuous model. Halving dt twice moves no spike by more than 0.005 ms.
    cfg, p, u, X = twin
    dt = cfg["dt"]
    fine = dt / 4
    t = fine * np.arange(4 * (u.size - 1) + 1)
    Xf = rk4(np.array(cfg["x0"]), p, inputs.generate(cfg["inputs"]["I_inj"], t, "I_inj"), fine)
    coarse, ref = spike_times(X[:, 0], dt), spike_times(Xf[:, 0], fine)
    assert coarse.size == ref.size
    assert np.abs(coarse - ref).max() < 0.005
