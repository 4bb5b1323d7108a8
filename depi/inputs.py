"""Known input series for twin experiments: seeded generators of u(t) on a time grid.

A model's known inputs (for NaKL the injected current I_inj) enter F and the RK4
integration, not the action as states. A twin experiment makes them with one generator
per input, set in the config as ``twin.inputs.<name>: {kind: ..., ...}``:

``constant`` {value}
    u(t) = value.
``steps`` {levels, duration, cyclic = true, start = 0.0}
    Piecewise constant: level k holds on [start + k duration, start + (k+1) duration);
    cyclic repeats the levels, otherwise times before the first level take the first and
    times after the last level take the last.
``lorenz63`` {scale, time_scale, seed, offset = 0.0, component = "x", start = t[0]}
    A chaotic waveform (the stimulus of the NaKL data-assimilation literature): the
    Lorenz63 system dx/ds = sigma (y - x), dy/ds = x (rho - z) - y, dz/ds = x y - beta z
    (sigma = 10, rho = 28, beta = 8/3) in its own time s = time_scale (t - start), from
    a state drawn from ``seed`` and run for :data:`SPINUP` time units onto the attractor
    first (RK4 steps of :data:`SPINUP_STEP`), then integrated by RK4 in steps of at most
    :data:`MAX_STEP` (and never across a grid time). u = offset + scale (c - mean_c) / sd_c
    for the chosen component c, with the attractor's long-run mean and standard
    deviation (:data:`NORMALISERS`): ``offset`` is u's long-run mean and ``scale`` its
    long-run standard deviation. The waveform starts at ``start`` (default: the grid's
    first time, so a grid that starts earlier, for a spin-up, shifts it; give ``start``
    to sample one waveform on different grids).
``sine`` {amplitude, period, offset = 0.0, phase = 0.0}
    u(t) = offset + amplitude sin(2 pi t / period + phase).
``chirp`` {amplitude, f0, f1, duration, offset = 0.0, start = 0.0}
    u(t) = offset + amplitude sin(2 pi (f0 tau + (f1 - f0) tau^2 / (2 duration))),
    tau = t - start: the frequency (cycles per time unit) goes linearly from f0 at tau = 0
    to f1 at tau = duration (and on at that rate).

Series are produced on the grid only (depi's RK4 takes u at half steps as the mean of
the two grid values). The grid may start at negative times (the twin's spin-up).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from depi._jit import jit

#: Lorenz63 time units run before the series starts, so it starts on the attractor, and
#: the RK4 step of that run. They define the map from a seed to a starting state: changing
#: either changes every lorenz63 series.
SPINUP = 50.0
SPINUP_STEP = 0.005
#: Largest RK4 step between grid times, in Lorenz63 time units: the waveform differs
#: from the exact Lorenz63 solution by about 5e-8 after 2 time units (3e-5 with 0.005),
#: so grids of different spacing sample the same waveform.
MAX_STEP = 0.001
#: Long-run (mean, standard deviation) of x, y and z on the Lorenz63 attractor (measured
#: over 10,000 time units from four random starts; they agree to 0.1 %).
NORMALISERS = {"x": (0.0, 7.92), "y": (0.0, 9.01), "z": (23.55, 8.63)}

_REQUIRED = object()


def _number(key, value):
    if not isinstance(value, numbers.Real) or isinstance(value, (bool, np.bool_)) or not math.isfinite(value):
        hint = " (YAML reads 1e3 and 1.0e3 as strings: write 1.0e+3)" if isinstance(value, str) else ""
        raise ValueError(f"{key}: must be a finite number, got {value!r}{hint}")
    return float(value)


def _positive(key, value):
    value = _number(key, value)
    if value <= 0.0:
        raise ValueError(f"{key}: must be > 0, got {value!r}")
    return value


def _nonnegative(key, value):
    value = _number(key, value)
    if value < 0.0:
        raise ValueError(f"{key}: must be >= 0, got {value!r}")
    return value


def _flag(key, value):
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{key}: must be true or false, got {value!r}")
    return bool(value)


def _seed(key, value):
    if not isinstance(value, (numbers.Integral, np.integer)) or isinstance(value, (bool, np.bool_)) or value < 0:
        raise ValueError(f"{key}: must be an integer >= 0, got {value!r}")
    return int(value)


def _levels(key, value):
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) == 0:
        raise ValueError(f"{key}: must be a non-empty list of numbers, got {value!r}")
    return tuple(_number(f"{key}[{i}]", v) for i, v in enumerate(value))


def _component(key, value):
    if value not in NORMALISERS:
        raise ValueError(f"{key}: must be one of {sorted(NORMALISERS)}, got {value!r}")
    return value


def _optional_number(key, value):
    return None if value is None else _number(key, value)


#: kind -> {key: (checker, default)}; keys without a default are required.
KINDS = {
    "constant": {"value": (_number, _REQUIRED)},
    "steps": {
        "levels": (_levels, _REQUIRED),
        "duration": (_positive, _REQUIRED),
        "cyclic": (_flag, True),
        "start": (_number, 0.0),
    },
    "lorenz63": {
        "scale": (_number, _REQUIRED),
        "time_scale": (_positive, _REQUIRED),
        "seed": (_seed, _REQUIRED),
        "offset": (_number, 0.0),
        "component": (_component, "x"),
        "start": (_optional_number, None),
    },
    "sine": {
        "amplitude": (_number, _REQUIRED),
        "period": (_positive, _REQUIRED),
        "offset": (_number, 0.0),
        "phase": (_number, 0.0),
    },
    "chirp": {
        "amplitude": (_number, _REQUIRED),
        "f0": (_nonnegative, _REQUIRED),
        "f1": (_nonnegative, _REQUIRED),
        "duration": (_positive, _REQUIRED),
        "offset": (_number, 0.0),
        "start": (_number, 0.0),
    },
}


def check(spec: dict, name: str) -> dict:
    """Validate one input's generator settings; return them with the defaults filled in.

    Parameters
    ----------
    spec : dict
        ``{"kind": ..., <the kind's keys>}``, as under ``twin.inputs.<name>`` in a config.
    name : str
        The input's name (for the error messages).

    Returns
    -------
    dict
        A new dict: ``kind`` and every key of that kind.

    Raises
    ------
    ValueError
        Naming ``twin.inputs.<name>.<key>`` and the bad value: an unknown kind or key, a
        missing required key, a value of the wrong type or range.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"twin.inputs: an input name must be a non-empty string, got {name!r}")
    where = f"twin.inputs.{name}"
    if not isinstance(spec, dict):
        raise ValueError(f"{where}: must be a mapping with a 'kind' key, got {spec!r}")
    kind = spec.get("kind", _REQUIRED)
    if kind is _REQUIRED:
        raise ValueError(f"{where}.kind: required, one of {sorted(KINDS)}")
    if not isinstance(kind, str) or kind not in KINDS:
        raise ValueError(f"{where}.kind: unknown kind {kind!r}; known: {sorted(KINDS)}")
    keys = KINDS[kind]
    for key in spec:
        if key != "kind" and key not in keys:
            raise ValueError(f"{where}.{key}: unknown key for kind {kind!r} (known: {sorted(keys)}), "
                             f"got {key}: {spec[key]!r}")  # fmt: skip
    out = {"kind": kind}
    for key, (checker, default) in keys.items():
        if key in spec:
            out[key] = checker(f"{where}.{key}", spec[key])
        elif default is _REQUIRED:
            raise ValueError(f"{where}.{key}: required for kind {kind!r}")
        else:
            out[key] = default
    return out


def generate(spec: dict, t: np.ndarray, name: str) -> np.ndarray:
    """The known input u on the time grid ``t``.

    Parameters
    ----------
    spec : dict
        The generator's settings, see the module docstring and :func:`check`.
    t : (N,) float64
        Strictly increasing, finite grid times (may start negative).
    name : str
        The input's name (for the error messages).

    Returns
    -------
    u : (N,) float64
        Deterministic given ``spec`` and ``t`` (``lorenz63`` draws its start from ``seed``).
    """
    spec = check(spec, name)
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"t: must be a non-empty 1-D array of times, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("t: must be finite")
    if t.size > 1 and not np.all(np.diff(t) > 0.0):
        raise ValueError("t: must be strictly increasing")
    kind = spec["kind"]
    if kind == "constant":
        return np.full(t.shape, spec["value"])
    if kind == "steps":
        levels = np.asarray(spec["levels"])
        # A grid time a rounding error short of a switch (dt * n) takes the new level.
        k = np.floor((t - spec["start"]) / spec["duration"] + 1e-9).astype(np.int64)
        k = k % levels.size if spec["cyclic"] else np.clip(k, 0, levels.size - 1)
        return levels[k]
    if kind == "sine":
        return spec["offset"] + spec["amplitude"] * np.sin(2.0 * np.pi * t / spec["period"] + spec["phase"])
    if kind == "chirp":
        tau = t - spec["start"]
        cycles = spec["f0"] * tau + (spec["f1"] - spec["f0"]) * tau * tau / (2.0 * spec["duration"])
        return spec["offset"] + spec["amplitude"] * np.sin(2.0 * np.pi * cycles)
    return _lorenz63(spec, t, name)


def _lorenz63(spec, t, name):
    start = t[0] if spec["start"] is None else spec["start"]
    if t[0] < start:
        raise ValueError(f"t: starts at {t[0]!r}, before twin.inputs.{name}.start = {start!r} "
                         "(Lorenz63 cannot be run backwards)")  # fmt: skip
    rng = np.random.default_rng(spec["seed"])
    state = rng.uniform(-10.0, 10.0, 3) + np.array([0.0, 0.0, 25.0])
    steps = int(round(SPINUP / SPINUP_STEP))
    _l63_advance(state, SPINUP / steps, steps)
    s = spec["time_scale"] * (t - start)
    out = np.empty((t.size, 3))
    _l63_sample(state, np.concatenate(([0.0], s)), MAX_STEP, out)
    mean, sd = NORMALISERS[spec["component"]]
    c = out[:, "xyz".index(spec["component"])]
    return spec["offset"] + spec["scale"] * (c - mean) / sd


@jit
def _l63_rk4(state, h):
    x, y, z = state[0], state[1], state[2]
    k1x, k1y, k1z = 10.0 * (y - x), x * (28.0 - z) - y, x * y - 8.0 / 3.0 * z
    ax, ay, az = x + 0.5 * h * k1x, y + 0.5 * h * k1y, z + 0.5 * h * k1z
    k2x, k2y, k2z = 10.0 * (ay - ax), ax * (28.0 - az) - ay, ax * ay - 8.0 / 3.0 * az
    ax, ay, az = x + 0.5 * h * k2x, y + 0.5 * h * k2y, z + 0.5 * h * k2z
    k3x, k3y, k3z = 10.0 * (ay - ax), ax * (28.0 - az) - ay, ax * ay - 8.0 / 3.0 * az
    ax, ay, az = x + h * k3x, y + h * k3y, z + h * k3z
    k4x, k4y, k4z = 10.0 * (ay - ax), ax * (28.0 - az) - ay, ax * ay - 8.0 / 3.0 * az
    state[0] = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
    state[1] = y + h / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
    state[2] = z + h / 6.0 * (k1z + 2.0 * k2z + 2.0 * k3z + k4z)


@jit
def _l63_advance(state, h, steps):
    for _ in range(steps):
        _l63_rk4(state, h)


@jit
def _l63_sample(state, s, max_step, out):
    """out[i] = the state at Lorenz63 time s[i + 1], from ``state`` at s[0]."""
    for i in range(out.shape[0]):
        span = s[i + 1] - s[i]
        if span > 0.0:
            # A span of max_step up to rounding is one step, not two.
            steps = max(1, int(np.ceil(span / max_step - 1e-9)))
            _l63_advance(state, span / steps, steps)
        out[i, 0] = state[0]
        out[i, 1] = state[1]
        out[i, 2] = state[2]
