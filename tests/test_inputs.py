"""Known input series (depi/inputs.py): exact values of the simple kinds, the Lorenz63
waveform against an independent integrator and its attractor statistics, determinism,
and an error naming twin.inputs.<name>.<key> for every bad setting."""

import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from depi import inputs

L63 = {"kind": "lorenz63", "scale": 10.0, "offset": 12.0, "time_scale": 0.05, "seed": 8}
T = 0.02 * np.arange(5001)


def test_constant_is_exact():
    u = inputs.generate({"kind": "constant", "value": 3.25}, np.array([-1.0, 0.0, 2.5]), "I_inj")
    assert u.dtype == np.float64
    np.testing.assert_array_equal(u, [3.25, 3.25, 3.25])


def test_steps_cyclic_including_negative_times():
    t = np.arange(-6, 10) * 0.25  # -1.5 .. 2.25
    u = inputs.generate({"kind": "steps", "levels": [1, 2, 3], "duration": 0.5}, t, "I_inj")
    # level k on [0.5 k, 0.5 (k+1)), k taken mod 3: -1.5 -> k = -3 -> level 1
    expected = [1, 1, 2, 2, 3, 3, 1, 1, 2, 2, 3, 3, 1, 1, 2, 2]
    np.testing.assert_array_equal(u, expected)


def test_steps_switch_exactly_at_grid_times():
    # t = 0.02 n: 0.02 * 150 = 3.0000000000000004 but 0.02 * 350 = 6.999999999999999;
    # the grid time at a switch takes the new level either way.
    t = 0.02 * np.arange(501)
    u = inputs.generate({"kind": "steps", "levels": [0.0, 5.0, -5.0], "duration": 1.0, "start": 1.0}, t, "I_inj")
    n = np.arange(501)
    k = (n - 50) // 50 % 3
    np.testing.assert_array_equal(u, np.array([0.0, 5.0, -5.0])[k])


def test_steps_not_cyclic_hold_the_first_and_last_level():
    t = np.array([-5.0, 0.0, 0.99, 1.0, 2.5, 100.0])
    spec = {"kind": "steps", "levels": [4.0, 7.0, 9.0], "duration": 1.0, "cyclic": False}
    np.testing.assert_array_equal(inputs.generate(spec, t, "I_inj"), [4.0, 4.0, 4.0, 7.0, 9.0, 9.0])


def test_sine_values():
    spec = {"kind": "sine", "amplitude": 2.0, "period": 8.0, "offset": 1.0}
    u = inputs.generate(spec, np.array([0.0, 2.0, 4.0, 6.0]), "I_inj")
    np.testing.assert_allclose(u, [1.0, 3.0, 1.0, -1.0], atol=1e-14)
    shifted = inputs.generate(dict(spec, phase=np.pi / 2), np.array([0.0]), "I_inj")
    assert shifted[0] == pytest.approx(3.0, abs=1e-14)


def test_chirp_sweeps_its_frequencies():
    # From f0 to f1 over the duration: (f0 + f1) / 2 * duration = 21 cycles, so 41 zero
    # crossings strictly inside; and the local period is 1 / f(tau), f = f0 + (f1 - f0) tau / duration.
    spec = {"kind": "chirp", "amplitude": 1.0, "f0": 0.01, "f1": 0.2, "duration": 200.0, "start": 10.0}
    t = 10.0 + 0.001 * np.arange(1, 200_000)
    u = inputs.generate(spec, t, "I_inj")
    crossings = np.flatnonzero(np.sign(u[:-1]) != np.sign(u[1:]))
    assert crossings.size == 2 * 21 - 1
    last_period = 2 * (t[crossings[-1]] - t[crossings[-2]])
    tau = 0.5 * (t[crossings[-1]] + t[crossings[-2]]) - 10.0
    assert last_period == pytest.approx(1 / (0.01 + 0.19 * tau / 200.0), rel=1e-3)


def test_lorenz63_is_deterministic_and_seeds_differ():
    a = inputs.generate(L63, T, "I_inj")
    np.testing.assert_array_equal(a, inputs.generate(dict(L63), T.copy(), "I_inj"))
    b = inputs.generate(dict(L63, seed=9), T, "I_inj")
    assert np.abs(a - b).max() > 10.0  # a different waveform, not a small perturbation


def test_lorenz63_scale_and_offset_are_affine():
    unit = inputs.generate(dict(L63, scale=1.0, offset=0.0), T, "I_inj")
    np.testing.assert_allclose(inputs.generate(L63, T, "I_inj"), 12.0 + 10.0 * unit, rtol=0, atol=1e-12)


@pytest.mark.parametrize("component", ["x", "y", "z"])
def test_lorenz63_long_run_mean_and_sd_are_offset_and_scale(component):
    # 2,000 Lorenz63 time units: the attractor's statistics, so u's mean is the offset and
    # its sd the scale (within sampling error), and u stays bounded (the attractor's
    # extremes are within 3.2 standard deviations of the mean in every component).
    spec = {"kind": "lorenz63", "scale": 2.0, "offset": -1.0, "time_scale": 1.0, "seed": 0, "component": component}
    u = inputs.generate(spec, 0.01 * np.arange(200_001), "I_inj")
    assert abs(u.mean() - -1.0) < 0.15 * 2.0
    assert u.std() == pytest.approx(2.0, rel=0.05)
    assert np.all(np.abs(u - -1.0) < 3.2 * 2.0)


def test_lorenz63_is_not_periodic():
    # x switches lobes irregularly: the times between sign changes vary widely (a
    # periodic waveform would give a coefficient of variation near 0), and the
    # autocorrelation has died away at long lags.
    spec = {"kind": "lorenz63", "scale": 1.0, "time_scale": 1.0, "seed": 3}
    u = inputs.generate(spec, 0.01 * np.arange(100_001), "I_inj")
    switches = np.flatnonzero(np.sign(u[:-1]) != np.sign(u[1:]))
    gaps = np.diff(switches)
    assert switches.size > 50 and gaps.std() / gaps.mean() > 0.5
    c = u - u.mean()
    for lag in (1000, 2000, 5000):  # 10, 20, 50 time units
        assert abs(np.dot(c[:-lag], c[lag:]) / np.dot(c, c)) < 0.3


def test_lorenz63_integrator_against_scipy():
    def f(_, s):
        x, y, z = s
        return [10.0 * (y - x), x * (28.0 - z) - y, x * y - 8.0 / 3.0 * z]

    s0 = np.array([1.0, -2.0, 20.0])
    times = np.linspace(0.0, 2.0, 41)
    ref = solve_ivp(f, (0.0, 2.0), s0, method="DOP853", t_eval=times[1:], rtol=1e-12, atol=1e-12).y.T
    out = np.empty((40, 3))
    inputs._l63_sample(s0.copy(), times, inputs.MAX_STEP, out)
    np.testing.assert_allclose(out, ref, atol=1e-6)


def test_lorenz63_solves_lorenz63_in_scaled_time():
    # Undo the normalisation of the three components of one seed: the state (x, y, z)
    # must satisfy d(x, y, z)/dt = time_scale * F(x, y, z), checked by central
    # differences (error ~ (0.001)^2 / 6 * |F''| ~ 1e-4 of |F|, below the 1e-3 tolerance,
    # while a 1e-3 error in the time scaling or a normaliser would show).
    ts = 0.1
    t = 0.01 * np.arange(3001)
    state = []
    for c in "xyz":
        u = inputs.generate({"kind": "lorenz63", "scale": 1.0, "time_scale": ts, "seed": 5, "component": c}, t, "I")
        mean, sd = inputs.NORMALISERS[c]
        state.append(mean + sd * u)
    x, y, z = np.array(state)
    F = np.array([10.0 * (y - x), x * (28.0 - z) - y, x * y - 8.0 / 3.0 * z])[:, 1:-1]
    fd = (np.array(state)[:, 2:] - np.array(state)[:, :-2]) / (2 * 0.01)
    assert np.abs(fd - ts * F).max() < 1e-3 * ts * np.abs(F).max()
    assert np.abs(fd - 1.001 * ts * F).max() > 1e-3 * ts * np.abs(F).max()


def test_lorenz63_time_scale_and_grid():
    # time_scale 2 on t is time_scale 1 on 2 t (the same Lorenz63 times), and a coarse
    # grid samples the same waveform as a fine one (to RK4 accuracy over 4 time units).
    fine = inputs.generate(dict(L63, time_scale=1.0), 0.001 * np.arange(4001), "I_inj")
    fast = inputs.generate(dict(L63, time_scale=2.0), 0.0005 * np.arange(4001), "I_inj")
    coarse = inputs.generate(dict(L63, time_scale=1.0), 0.1 * np.arange(41), "I_inj")
    np.testing.assert_allclose(fast, fine, rtol=0, atol=1e-6 * 10.0)
    np.testing.assert_allclose(coarse, fine[::100], rtol=0, atol=1e-6 * 10.0)


def test_lorenz63_start():
    # By default the waveform starts at t[0] (the start of a spin-up, if any); with an
    # explicit start a later grid samples the same waveform.
    t = 0.02 * np.arange(-500, 2001)
    whole = inputs.generate(L63, t, "I_inj")
    np.testing.assert_array_equal(whole, inputs.generate(dict(L63, start=-10.0), t, "I_inj"))
    later = inputs.generate(dict(L63, start=-10.0), t[500:], "I_inj")
    np.testing.assert_allclose(later, whole[500:], rtol=0, atol=1e-4)
    with pytest.raises(ValueError, match=re.escape("before twin.inputs.I_inj.start = 0.0")):
        inputs.generate(dict(L63, start=0.0), t, "I_inj")


def test_check_fills_defaults():
    assert inputs.check(L63, "I_inj") == dict(L63, component="x", start=None)
    assert inputs.check({"kind": "steps", "levels": [1, 2], "duration": 1}, "I") == {
        "kind": "steps", "levels": (1.0, 2.0), "duration": 1.0, "cyclic": True, "start": 0.0}  # fmt: skip


BAD = [
    # (spec, the key named, the value quoted)
    ({"value": 1.0}, "kind", "required"),
    ({"kind": "square", "value": 1.0}, "kind", "'square'"),
    ({"kind": 3}, "kind", "3"),
    ({"kind": "constant"}, "value", "required for kind 'constant'"),
    ({"kind": "constant", "value": 1.0, "amplitude": 2.0}, "amplitude", "amplitude: 2.0"),
    ({"kind": "constant", "value": "5"}, "value", "'5'"),
    ({"kind": "constant", "value": True}, "value", "True"),
    ({"kind": "constant", "value": float("nan")}, "value", "nan"),
    ({"kind": "constant", "value": None}, "value", "None"),
    ({"kind": "steps", "levels": [], "duration": 1.0}, "levels", "[]"),
    ({"kind": "steps", "levels": 3.0, "duration": 1.0}, "levels", "3.0"),
    ({"kind": "steps", "levels": [1.0, "a"], "duration": 1.0}, "levels[1]", "'a'"),
    ({"kind": "steps", "levels": [1.0], "duration": 0.0}, "duration", "0.0"),
    ({"kind": "steps", "levels": [1.0], "duration": -2}, "duration", "-2"),
    ({"kind": "steps", "levels": [1.0], "duration": 1.0, "cyclic": "yes"}, "cyclic", "'yes'"),
    ({"kind": "steps", "levels": [1.0], "duration": 1.0, "cyclic": 1}, "cyclic", "1"),
    ({"kind": "steps", "levels": [1.0], "duration": 1.0, "start": float("inf")}, "start", "inf"),
    ({"kind": "steps", "levels": [1.0]}, "duration", "required"),
    (dict(L63, scale="10"), "scale", "'10'"),
    (dict(L63, offset=[1.0]), "offset", "[1.0]"),
    (dict(L63, time_scale=0.0), "time_scale", "0.0"),
    (dict(L63, time_scale=-0.05), "time_scale", "-0.05"),
    (dict(L63, seed=-1), "seed", "-1"),
    (dict(L63, seed=1.5), "seed", "1.5"),
    (dict(L63, seed=True), "seed", "True"),
    (dict(L63, component="w"), "component", "'w'"),
    (dict(L63, start="0"), "start", "'0'"),
    (dict(L63, sigma=10.0), "sigma", "sigma: 10.0"),
    ({k: v for k, v in L63.items() if k != "seed"}, "seed", "required for kind 'lorenz63'"),
    ({"kind": "sine", "amplitude": 1.0, "period": 0.0}, "period", "0.0"),
    ({"kind": "sine", "period": 1.0}, "amplitude", "required"),
    ({"kind": "sine", "amplitude": 1.0, "period": 1.0, "phase": "pi"}, "phase", "'pi'"),
    ({"kind": "chirp", "amplitude": 1.0, "f0": -0.1, "f1": 1.0, "duration": 1.0}, "f0", "-0.1"),
    ({"kind": "chirp", "amplitude": 1.0, "f0": 0.1, "f1": 1.0, "duration": 0}, "duration", "0"),
    ({"kind": "chirp", "amplitude": 1.0, "f0": 0.1, "duration": 1.0}, "f1", "required"),
]


@pytest.mark.parametrize(("spec", "key", "quoted"), BAD)
def test_every_bad_setting_names_its_key_and_value(spec, key, quoted):
    with pytest.raises(ValueError) as err:
        inputs.generate(spec, T, "I_inj")
    message = str(err.value)
    assert message.startswith(f"twin.inputs.I_inj.{key}: "), message
    assert quoted in message, message


def test_yaml_exponent_without_sign_gets_a_hint():
    # PyYAML (YAML 1.1) reads 1.0e4 as the string '1.0e4'.
    with pytest.raises(ValueError, match=re.escape("twin.inputs.I_inj.scale: must be a finite number, got '1.0e4'")):
        inputs.generate(dict(L63, scale="1.0e4"), T, "I_inj")


@pytest.mark.parametrize("spec", [None, [1.0], "lorenz63"])
def test_spec_must_be_a_mapping(spec):
    with pytest.raises(ValueError, match=re.escape(f"twin.inputs.I_inj: must be a mapping with a 'kind' key, got {spec!r}")):
        inputs.generate(spec, T, "I_inj")


@pytest.mark.parametrize("name", ["", None, 3])
def test_name_must_be_a_string(name):
    with pytest.raises(ValueError, match=re.escape(f"twin.inputs: an input name must be a non-empty string, got {name!r}")):
        inputs.generate({"kind": "constant", "value": 1.0}, T, name)


@pytest.mark.parametrize(
    ("t", "message"),
    [
        (np.zeros((2, 2)), "t: must be a non-empty 1-D array of times, got shape (2, 2)"),
        (np.array([]), "t: must be a non-empty 1-D array of times, got shape (0,)"),
        (np.array([0.0, np.nan]), "t: must be finite"),
        (np.array([0.0, 1.0, 1.0]), "t: must be strictly increasing"),
        (np.array([1.0, 0.0]), "t: must be strictly increasing"),
    ],
)
def test_bad_time_grids(t, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        inputs.generate({"kind": "constant", "value": 1.0}, t, "I_inj")
