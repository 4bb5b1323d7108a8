"""The seeding's splice (``relax_splice``, :func:`depi.burnin.splice`): the terms of A0 per
path value against a NumPy reference, the splice taking each tile from the relaxation
lowest there, reaching the truth's minimum on a large system where no relaxation does,
and nothing changed where there is nothing to splice."""

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import random_problem
from naive import action, lorenz96_F

from depi import config
from depi.burnin import Seeding, extend_by_forecast, seed_by_relaxation, splice
from depi.experiment import make_problem, twin_data
from depi.models import get_model
from depi.problem import Observations, Problem
from depi.relax import relax
from depi.schedule import SamplerSettings, splices

ROOT = Path(__file__).resolve().parents[1]


def naive_terms(problem, path, params):
    """The terms of A0 per path value, from the vector field by ``np.roll`` (tests/naive.py)."""
    t = problem.target
    g = path[1:] - path[:-1] - t.hdt * (lorenz96_F(path[1:], params) + lorenz96_F(path[:-1], params))
    r = np.where(t.mask, t.y - path, 0.0)
    if t.kind == 0:
        meas = 0.5 * t.Rm[None, :] * r**2
    else:
        meas = 4.0 * np.log1p(0.5 * t.Rm[None, :] * r**2)
    out = np.where(t.mask, meas, 0.0)
    out[:-1] += 0.5 * t.Rf * t.wf * g**2
    return out


@pytest.mark.parametrize("measurement", ["gaussian", "lorentzian"])
def test_the_terms_per_value_add_up_to_A0_and_match_numpy(measurement):
    problem = random_problem("lorenz96", 12, 30, 3, measurement=measurement)
    rng = np.random.default_rng(5)
    path, params = rng.normal(0.0, 3.0, (31, 12)), np.array([8.3])
    terms = problem.site_terms(path, params)
    assert terms.shape == (31, 12)
    np.testing.assert_allclose(terms, naive_terms(problem, path, params), rtol=1e-12)
    t = problem.target
    reference = action(lorenz96_F, path, params, t.y, t.mask, t.Rm, t.Rf * t.wf, problem.obs.dt, measurement)
    assert terms.sum() == pytest.approx(reference, rel=1e-12)
    assert terms.sum() == pytest.approx(problem.action(path, params), rel=1e-12)


def relaxation(problem, path, params):
    return SimpleNamespace(path=path, params=params, action=problem.action(path, params))


def test_the_splice_takes_each_run_from_the_relaxation_lowest_there():
    """Three paths, each a trajectory through exact data (A0 = 0) spoiled on other
    components: the splice is the trajectory wherever one of them has it, and where a run
    is spoiled in all three it keeps the least spoiled. Picking whole relaxations by A0
    could not do this."""
    rng = np.random.default_rng(2)
    params, mask = np.array([8.0]), rng.random((21, 40)) < 0.4
    weights = dict(Rm=8.0, Rf=100.0, measurement="gaussian")
    blank = Problem(get_model("lorenz96"), Observations(np.zeros((21, 40)), mask, 0.05), **weights)
    good = extend_by_forecast(blank, rng.normal(0.0, 3.0, (1, 40)), params)  # a trajectory: every g = 0
    problem = Problem(blank.model, Observations(good, mask, 0.05), **weights)  # and exact data: A0 = 0
    assert problem.action(good, params) < 1e-20
    spoil = {0: [(0, 3.0), (20, 1.0)], 1: [(10, 3.0), (20, 2.0)], 2: [(30, 3.0), (20, 3.0), (10, 0.5)]}
    paths = []
    for i in range(3):
        p = good.copy()
        for lo, size in spoil[i]:
            p[:, lo + 2 : lo + 8] += size  # inside the run, so that neighbouring runs' residuals stay put
        paths.append(p)
    rel = [relaxation(problem, p, params) for p in paths]
    out = splice(problem, rel, 10)
    assert out is not None
    path, p_out = out
    lowest = int(np.argmin([r.action for r in rel]))
    np.testing.assert_array_equal(p_out, rel[lowest].params)
    for lo in (0, 10, 30):  # some relaxation has these runs unspoiled
        np.testing.assert_array_equal(path[:, lo : lo + 10], good[:, lo : lo + 10])
    np.testing.assert_array_equal(path[:, 20:30], paths[0][:, 20:30])  # the least spoiled there
    assert problem.action(path, params) < min(r.action for r in rel)


def test_nothing_to_splice():
    problem = random_problem("lorenz96", 20, 10, 1)
    rng = np.random.default_rng(3)
    params = np.array([8.0])
    rel = [relaxation(problem, rng.normal(0.0, 1.0, (11, 20)), params) for _ in range(3)]
    best = min(rel, key=lambda r: r.action)
    assert splice(problem, rel, 0) is None and splice(problem, rel, 20) is None and splice(problem, rel, 50) is None
    assert splice(problem, rel[:1], 5) is None
    assert splice(problem, [best, best], 5) is None  # the lowest is lowest on every run
    s = SamplerSettings(relax_starts=4, relax_splice=5)
    assert splices(20, s) and not splices(5, s) and not splices(4, s)
    assert not splices(20, dataclasses.replace(s, relax_starts=1))
    with pytest.raises(ValueError, match=r"relax_splice: must be an integer >= 0, got -1"):
        SamplerSettings(relax_splice=-1)


def test_seeding_unchanged_where_there_is_nothing_to_splice():
    """config.yaml's relax_splice: 20 at D = 20 (the paper's experiment): the seeding is the
    same draws and the same start bit for bit as without it."""
    problem = random_problem("lorenz96", 20, 16, 4)
    base = SamplerSettings(kernel="hmc", burnin="relax", relax_starts=3, relax_ladder=3, relax_transitions=3)
    a = seed_by_relaxation(problem, base, np.random.default_rng(8))
    b = seed_by_relaxation(problem, dataclasses.replace(base, relax_splice=20), np.random.default_rng(8))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert Seeding.allocate(problem, dataclasses.replace(base, relax_splice=20)).splice == -1


def test_the_splice_finds_the_truths_basin_where_no_relaxation_does():
    """Lorenz96 at D = 100 (the scaling benchmark's twin, m = 40): four relaxations of the
    deterministic ladder all end in wrong minima (A0 591-1,437), each wrong in other
    places; their splice relaxes to the minimum relaxed from the truth (A0 332.96)."""
    raw = config.load(ROOT / "config" / "config.yaml").to_dict()
    raw["model"]["D"] = 100
    raw["twin"].update(m=40, m_pred=0, observed=[a for a in range(100) if a % 5 in (0, 3)])
    cfg = config.from_dict(raw)
    data = twin_data(cfg, m_pred=0, seed=1)
    problem = make_problem(cfg, data)
    truth = relax(problem, data.truth[:41].copy(), np.asarray(data.params, dtype=float), method="lbfgs", gtol=0.1)
    s = dataclasses.replace(cfg.sampler, relax_starts=4, relax_transitions=0)
    assert s.relax_splice == 20  # config.yaml's
    kept = Seeding.allocate(problem, s)
    path, params, actions = seed_by_relaxation(problem, s, np.random.default_rng(1), kept)
    assert actions.shape == (5,) and kept.splice == 4 and kept.winner == 4
    assert actions[:4].min() > truth.action + 200  # every relaxation in a wrong minimum
    assert problem.action(path, params) == pytest.approx(truth.action, rel=1e-6)
    assert np.abs(path - truth.path).max() < 0.05
    np.testing.assert_array_equal(kept.path[4, -1], path)
    s0 = dataclasses.replace(s, relax_splice=0)
    p0, q0, a0 = seed_by_relaxation(problem, s0, np.random.default_rng(1))
    np.testing.assert_array_equal(a0, actions[:4])  # the same relaxations without it
    assert problem.action(p0, q0) == pytest.approx(actions[:4].min(), rel=1e-12)


def test_tiles_in_time_splice_what_whole_columns_cannot():
    """Two trajectories through exact data spoiled on the same components, one early and one
    late: only tiles of fewer rows than the window can take each half from the other."""
    rng = np.random.default_rng(4)
    params, mask = np.array([8.0]), rng.random((41, 20)) < 0.4
    weights = dict(Rm=8.0, Rf=100.0, measurement="gaussian")
    blank = Problem(get_model("lorenz96"), Observations(np.zeros((41, 20)), mask, 0.05), **weights)
    good = extend_by_forecast(blank, rng.normal(0.0, 3.0, (1, 20)), params)
    problem = Problem(blank.model, Observations(good, mask, 0.05), **weights)
    early, late = good.copy(), good.copy()
    early[2:15, 3:8] += 2.0  # rows 2..14 and their residuals (to row 15) lie in the tile of rows 0..19
    late[24:37, 3:8] += 2.0
    rel = [relaxation(problem, p, params) for p in (early, late)]
    assert splice(problem, rel, 10) is None  # whole columns: each relaxation is spoiled in column 0..9
    path, _ = splice(problem, rel, 10, rows=20)
    np.testing.assert_array_equal(path, good)
    assert splices(20, SamplerSettings(relax_starts=2, relax_splice=20, relax_splice_rows=20))
