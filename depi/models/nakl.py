"""NaKL: a conductance-based neuron with sodium, potassium and leak currents.

States x = (V, m, h, n): membrane voltage V (mV) and the gating variables m, h, n (in
[0, 1]); time in ms; one known input, the injected current I_inj (uA/cm^2)::

    C dV/dt = I_inj(t) + g_Na m^3 h (E_Na - V) + g_K n^4 (E_K - V) + g_L (E_L - V)
    dz/dt   = (z_inf(V) - z) / tau_z(V)                       for z = m, h, n
    z_inf(V) = 1/2 [1 + tanh((V - V_z) / dV_z)]
    tau_z(V) = t0_z + t1_z [1 - tanh^2((V - V_z) / dV_z)]

C in uF/cm^2, conductances g in mS/cm^2, reversal potentials E and gating midpoints V_z
and widths dV_z in mV, time constants t0_z, t1_z in ms. h inactivates: dV_h < 0. This is
the tanh form of the path-integral / variational data-assimilation literature (Toth,
Kostuk, Meliza, Margoliash & Abarbanel, Biol. Cybern. 2011), with its standard true
parameter set :data:`TRUE_PARAMS`.

F_V reads V, m, h, n; F_m, F_h, F_n each read V and themselves (their rows of
:func:`reads` are padded by repeating the component itself, with derivative 0.0).

Default bounds (:data:`PARAMETERS`): wide physiological ranges around the true values,
so estimation is a real problem, with two hard constraints that keep every model inside
the bounds sane: every width keeps its sign and stays >= 5 mV in magnitude (h stays an
inactivation, no gate becomes a step), and t0_z >= 0.01 ms with t1_z > 0, so tau_z >= t0_z
> 0; at dt = 0.02 ms that keeps dt / tau_z <= 2, inside RK4's real-axis stability limit
(2.78), so the forecast of any parameter draw inside the bounds is stable.
"""

import sys

import numpy as np

from depi._jit import jit
from depi.models.base import model_from_module, register

NAME = "nakl"

#: name -> default (low, high) bounds; the order is the order of p.
PARAMETERS = {
    "C": (0.5, 2.0),
    "g_Na": (50.0, 200.0),
    "E_Na": (30.0, 70.0),
    "g_K": (5.0, 40.0),
    "E_K": (-100.0, -50.0),
    "g_L": (0.05, 1.0),
    "E_L": (-70.0, -40.0),
    "V_m": (-60.0, -20.0),
    "dV_m": (5.0, 30.0),
    "t0_m": (0.01, 1.0),
    "t1_m": (0.05, 2.0),
    "V_h": (-80.0, -40.0),
    "dV_h": (-30.0, -5.0),
    "t0_h": (0.1, 5.0),
    "t1_h": (1.0, 15.0),
    "V_n": (-75.0, -35.0),
    "dV_n": (10.0, 60.0),
    "t0_n": (0.1, 5.0),
    "t1_n": (1.0, 15.0),
}

INPUTS = ("I_inj",)
COMPONENTS = ("V", "m", "h", "n")
MIN_D = 4
MAX_D = 4
#: The seeding relaxations' random starts: V over its physiological span, gates in [0, 1].
STATE_RANGES = {"V": (-80.0, 40.0), "m": (0.0, 1.0), "h": (0.0, 1.0), "n": (0.0, 1.0)}

#: The standard true parameter set of the precision-annealing examples (NAKL.md).
TRUE_PARAMS = {
    "C": 1.0, "g_Na": 120.0, "E_Na": 50.0, "g_K": 20.0, "E_K": -77.0, "g_L": 0.3, "E_L": -54.4,
    "V_m": -40.0, "dV_m": 15.0, "t0_m": 0.1, "t1_m": 0.4,
    "V_h": -60.0, "dV_h": -15.0, "t0_h": 1.0, "t1_h": 7.0,
    "V_n": -55.0, "dV_n": 30.0, "t0_n": 1.0, "t1_n": 5.0,
}  # fmt: skip

#: The twin experiments' initial state (V, m, h, n).
X0 = (-70.0, 0.1, 0.9, 0.1)

# Indices into p.
C, G_NA, E_NA, G_K, E_K, G_L, E_L = 0, 1, 2, 3, 4, 5, 6
GATE0 = 7  # gate z = 1, 2, 3 (m, h, n) has V_z, dV_z, t0_z, t1_z at GATE0 + 4 (z - 1) + 0..3


def reads(D):
    """``(4, 4)``: F_V reads V, m, h, n; F_z reads V, z, z, z (z = m, h, n)."""
    if D != 4:
        raise ValueError(f"D: nakl has exactly 4 components (V, m, h, n), got {D!r}")
    return np.array([[0, 1, 2, 3], [0, 1, 1, 1], [0, 2, 2, 2], [0, 3, 3, 3]], dtype=np.int64)


@jit
def component(x, p, u, b, reads):
    V = x[0]
    if b == 0:
        m = x[1]
        n2 = x[3] * x[3]
        na = p[G_NA] * m * m * m * x[2] * (p[E_NA] - V)
        k = p[G_K] * n2 * n2 * (p[E_K] - V)
        return (u[0] + na + k + p[G_L] * (p[E_L] - V)) / p[C]
    j = GATE0 + 4 * (b - 1)
    th = np.tanh((V - p[j]) / p[j + 1])
    tau = p[j + 2] + p[j + 3] * (1.0 - th * th)
    return (0.5 * (1.0 + th) - x[b]) / tau


@jit
def component_grad(x, p, u, b, reads, dx, dp):
    for k in range(dp.shape[0]):
        dp[k] = 0.0
    V = x[0]
    if b == 0:
        m, h, n = x[1], x[2], x[3]
        c = p[C]
        m3h = m * m * m * h
        n4 = n * n * n * n
        ina = p[G_NA] * m3h * (p[E_NA] - V)
        ik = p[G_K] * n4 * (p[E_K] - V)
        il = p[G_L] * (p[E_L] - V)
        dx[0] = -(p[G_NA] * m3h + p[G_K] * n4 + p[G_L]) / c
        dx[1] = 3.0 * p[G_NA] * m * m * h * (p[E_NA] - V) / c
        dx[2] = p[G_NA] * m * m * m * (p[E_NA] - V) / c
        dx[3] = 4.0 * p[G_K] * n * n * n * (p[E_K] - V) / c
        dp[C] = -(u[0] + ina + ik + il) / (c * c)
        dp[G_NA] = m3h * (p[E_NA] - V) / c
        dp[E_NA] = p[G_NA] * m3h / c
        dp[G_K] = n4 * (p[E_K] - V) / c
        dp[E_K] = p[G_K] * n4 / c
        dp[G_L] = (p[E_L] - V) / c
        dp[E_L] = p[G_L] / c
        return
    j = GATE0 + 4 * (b - 1)
    width = p[j + 1]
    s = (V - p[j]) / width
    th = np.tanh(s)
    sech2 = 1.0 - th * th
    tau = p[j + 2] + p[j + 3] * sech2
    f = (0.5 * (1.0 + th) - x[b]) / tau
    # dF/ds: z_inf' = sech2 / 2 and tau' = -2 t1 th sech2 (quotient rule).
    dfds = sech2 * (0.5 + 2.0 * p[j + 3] * th * f) / tau
    dx[0] = dfds / width
    dx[1] = -1.0 / tau
    dx[2] = 0.0
    dx[3] = 0.0
    dp[j] = -dfds / width
    dp[j + 1] = -dfds * s / width
    dp[j + 2] = -f / tau
    dp[j + 3] = -f * sech2 / tau


MODEL = register(model_from_module(sys.modules[__name__]))
