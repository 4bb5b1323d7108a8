"""Bad input gets a ValueError naming the field and the value."""

import numpy as np
import pytest
from conftest import twin_settings

from depi.forecast import forecast
from depi.models import get_model
from depi.problem import Observations, Problem
from depi.sampler import SamplerSettings, init_state, sample
from depi.twin import make_twin

L96 = get_model("lorenz96")


ACTION = dict(Rm=8.0, Rf=100.0, measurement="gaussian")


def obs(D=6, m=4):
    mask = np.zeros((m + 1, D), bool)
    mask[::2, 0] = True
    return Observations(np.where(mask, 1.0, np.nan), mask, 0.05)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(y=np.ones(5), mask=np.ones(5, bool), dt=0.1), r"y: .*shape"),
        (dict(y=np.ones((5, 4)), mask=np.ones((5, 3), bool), dt=0.1), r"mask: .*shape"),
        (dict(y=np.ones((5, 4)), mask=np.zeros((5, 4), bool), dt=0.1), r"mask: no observations"),
        (dict(y=np.full((5, 4), np.nan), mask=np.ones((5, 4), bool), dt=0.1), r"y: .*y\[0, 0\] = nan"),
        (dict(y=np.full((5, 4), np.inf), mask=np.eye(5, 4, dtype=bool), dt=0.1), r"y: .*inf"),
        (dict(y=np.ones((5, 4)), mask=np.ones((5, 4), bool), dt=0.0), r"dt: .*0\.0"),
    ],
)
def test_bad_observations(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Observations(**kwargs)


def test_nan_allowed_where_masked_out():
    y = np.full((5, 4), np.nan)
    y[0, 0] = 1.0
    mask = np.zeros((5, 4), bool)
    mask[0, 0] = True
    assert Observations(y, mask, 0.1).mask.sum() == 1


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(Rm=0.0), r"Rm: .*0\.0"),
        (dict(Rm=-1), r"Rm: .*-1"),
        (dict(Rf=0), r"Rf: .*0"),
        (dict(Rf=float("nan")), r"Rf: .*nan"),
        (dict(measurement="cauchy"), r"measurement: .*'cauchy'"),
        (dict(bounds=((5.0, 1.0),)), r"bounds.f: .*\(5\.0, 1\.0\)"),
        (dict(bounds=((0.0, 1.0), (0.0, 1.0))), r"bounds: .*2 bounds"),
    ],
)
def test_bad_problem(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Problem(L96, obs(), **{**ACTION, **kwargs})


def test_D_too_small():
    with pytest.raises(ValueError, match=r"D: lorenz96 needs D >= 4, got 3"):
        Problem(L96, obs(D=3), **ACTION)
    with pytest.raises(ValueError, match=r"D: .*got 3"):
        make_twin(L96, 3, [8.0], **twin_settings(observed=[0]))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(beta0=0.0), r"beta0: .*0\.0"),
        (dict(beta0=1.5), r"beta0: .*1\.5"),
        (dict(anneal_sweeps=-1), r"anneal_sweeps: .*-1"),
        (dict(thin=0), r"thin: .*0"),
        (dict(target_accept=1.0), r"target_accept: .*1\.0"),
        (dict(initial_step=-0.1), r"initial_step: .*-0\.1"),
        (dict(kernel="nuts"), r"kernel: .*'nuts'"),
        (dict(burnin="long"), r"burnin: .*'long'"),
        (dict(relax_starts=0), r"relax_starts: .*0"),
        (dict(relax_transitions=-1), r"relax_transitions: .*-1"),
        (dict(hmc_leapfrog=0), r"hmc_leapfrog: .*0"),
        (dict(hmc_step=0.0), r"hmc_step: .*0\.0"),
        (dict(hmc_jitter=1.0), r"hmc_jitter: .*1\.0"),
        (dict(hmc_target_accept=0.0), r"hmc_target_accept: .*0\.0"),
        (dict(hmc_trajectory=-1.0), r"hmc_trajectory: .*-1\.0"),
        (dict(hmc_trajectory=float("inf")), r"hmc_trajectory: .*inf"),
        (dict(hmc_factor_drop=-0.01), r"hmc_factor_drop: .*-0\.01"),
        (dict(hmc_factor_drop=1.0), r"hmc_factor_drop: .*1\.0"),
        (dict(blocks_rows=0), r"blocks_rows: .*0"),
        (dict(blocks_offsets=0), r"blocks_offsets: .*0"),
        (dict(blocks_rows=10, blocks_offsets=11), r"blocks_offsets: .*at most blocks_rows \(10\).*11"),
        (dict(kernel="blocks", hmc_adaptation="windows"), r"hmc_adaptation: kernel blocks .*dual-averaging.*'windows'"),
    ],
)
def test_bad_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SamplerSettings(**kwargs)


def test_bad_state():
    problem = Problem(L96, obs(), **ACTION)
    cfg = SamplerSettings(anneal_sweeps=2, settle_sweeps=2)
    state = init_state(problem, cfg, 0)
    state.params = np.array([25.0])
    with pytest.raises(ValueError, match=r"state.params.f: value 25.0 is outside its bounds \[0.0, 20.0\]"):
        sample(problem, cfg, state, 1)
    state = init_state(problem, cfg, 0)
    state.path = state.path[:-1]
    with pytest.raises(ValueError, match=r"state.path: must have shape \(5, 6\), got \(4, 6\)"):
        sample(problem, cfg, state, 1)
    with pytest.raises(ValueError, match=r"params.f: value -1.0 is outside"):
        problem.action(np.zeros((5, 6)), [-1.0])


def test_bad_twin_and_forecast_input():
    with pytest.raises(ValueError, match=r"observed: .*\[0, 20\]"):
        make_twin(L96, 20, [8.0], **twin_settings(observed=[0, 20]))
    with pytest.raises(ValueError, match=r"observed: no observed"):
        make_twin(L96, 20, [8.0], **twin_settings(observed=[]))
    with pytest.raises(ValueError, match=r"params: lorenz96 has 1 parameters, got \[8.0, 1.0\]"):
        make_twin(L96, 20, [8.0, 1.0], **twin_settings())
    with pytest.raises(ValueError, match=r"end_params: need shape \(2, 1\)"):
        forecast(L96, np.zeros((2, 6)), np.zeros((2, 2)), 0.05, 3)
    with pytest.raises(ValueError, match=r"model: unknown model 'lorenz63'"):
        get_model("lorenz63")


# The Python API refuses booleans, strings and non-finite numbers, naming the argument -------------
NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(t0=NAN), r"t0: .*nan"),
        (dict(t0=INF), r"t0: .*inf"),
        (dict(t0=True), r"t0: .*True"),
        (dict(dt=NAN), r"dt: .*nan"),
        (dict(dt=True), r"dt: .*True"),
        (dict(dt="0.05"), r"dt: .*'0.05'"),
        (dict(y=np.ones((5, 4), bool)), r"y: must be real numbers, .*bool"),
    ],
)
def test_observations_refuse_non_numbers(kwargs, match):
    args = dict(y=np.ones((5, 4)), mask=np.ones((5, 4), bool), dt=0.1) | kwargs
    with pytest.raises(ValueError, match=match):
        Observations(**args)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(Rm=True), r"Rm: .*True"),
        (dict(Rf=False), r"Rf: .*False"),
        (dict(Rm="8"), r"Rm: .*'8'"),
        (dict(Rm=INF), r"Rm: .*inf"),
        (dict(Rf=np.nan), r"Rf: .*nan"),
        (dict(bounds=((0.0, True),)), r"bounds.f: .*\(0\.0, True\)"),
        (dict(bounds=((0.0, NAN),)), r"bounds.f: .*nan"),
        (dict(bounds=((0.0, 1.0, 2.0),)), r"bounds.f: .*\(0\.0, 1\.0, 2\.0\)"),
        (dict(bounds=5), r"bounds: .*5"),
        (dict(measurement=["gaussian"]), r"measurement: .*\['gaussian'\]"),
    ],
)
def test_problem_refuses_non_numbers(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Problem(L96, obs(), **{**ACTION, **kwargs})


def test_problem_refuses_wrong_types():
    with pytest.raises(ValueError, match=r"model: .*'lorenz96'"):
        Problem("lorenz96", obs(), **ACTION)
    with pytest.raises(ValueError, match=r"obs: .*ndarray"):
        Problem(L96, np.zeros((5, 6)), **ACTION)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(params=[NAN]), r"params.f: .*nan"),
        (dict(params=[True]), r"params.f: .*True"),
        (dict(dt=NAN), r"dt: .*nan"),
        (dict(dt=True), r"dt: .*True"),
        (dict(m=True), r"m: .*True"),
        (dict(m=NAN), r"m: .*nan"),
        (dict(m_pred=INF), r"m_pred: .*inf"),
        (dict(spinup_steps=2.5), r"spinup_steps: .*2\.5"),
        (dict(sigma=NAN), r"sigma: .*nan"),
        (dict(sigma=True), r"sigma: .*True"),
        (dict(observed=[0.5]), r"observed: .*\[0\.5\]"),
        (dict(observed=[True, False]), r"observed: .*\[True, False\]"),
        (dict(obs_until=True), r"obs_until: .*True"),
        (dict(obs_until=NAN), r"obs_until: .*nan"),
        (dict(obs_until=81), r"obs_until: .*81"),
        (dict(D=NAN), r"D: .*nan"),
        (dict(D=True), r"D: .*True"),
    ],
)
def test_make_twin_refuses_bad_numbers(kwargs, match):
    args = dict(model=L96, D=20, params=[8.0]) | twin_settings() | kwargs
    with pytest.raises(ValueError, match=match):
        make_twin(**args)


def test_integrate_refuses_bad_numbers():
    from depi.twin import integrate

    with pytest.raises(ValueError, match=r"dt: .*nan"):
        integrate(L96, np.zeros(6), [8.0], NAN, 3)
    with pytest.raises(ValueError, match=r"steps: .*2\.5"):
        integrate(L96, np.zeros(6), [8.0], 0.05, 2.5)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(beta0=True), r"beta0: .*True"),
        (dict(adapt_gain=True), r"adapt_gain: .*True"),
        (dict(hmc_jitter=False), r"hmc_jitter: .*False"),
        (dict(initial_step="0.5"), r"initial_step: .*'0.5'"),
        (dict(target_accept=NAN), r"target_accept: .*nan"),
        (dict(hmc_step=INF), r"hmc_step: .*inf"),
        (dict(hmc_factor_drop=NAN), r"hmc_factor_drop: .*nan"),
        (dict(hmc_factor_drop=True), r"hmc_factor_drop: .*True"),
        (dict(thin=True), r"thin: .*True"),
        (dict(blocks_rows=2.5), r"blocks_rows: .*2\.5"),
        (dict(kernel=["hmc"]), r"kernel: .*\['hmc'\]"),
    ],
)
def test_settings_refuse_non_numbers(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SamplerSettings(**kwargs)


def test_numpy_and_integral_inputs_give_identical_twins():
    """Validation converts nothing for valid input: NumPy scalars give the same data."""
    a = make_twin(L96, 8, [8.0], **twin_settings(m=6, m_pred=2, spinup_steps=20, observed=[0, 3], seed=4,
                                                 obs_until=4))  # fmt: skip
    b = make_twin(L96, np.int64(8), np.array([8.0]), **twin_settings(
        dt=np.float64(0.05), m=np.int64(6), m_pred=np.int64(2), spinup_steps=np.int64(20),
        observed=np.array([0, 3]), seed=4, obs_until=np.int64(4)))  # fmt: skip
    np.testing.assert_array_equal(a.truth, b.truth)
    np.testing.assert_array_equal(a.obs.y, b.obs.y)


# Configs: every value checked at workflow start, naming the dotted key and the value -------------
@pytest.mark.parametrize("key", ["experiment", "compare_with"])
@pytest.mark.parametrize("name", ["..", ".", ".hidden", "trailing.", "a..b", "a/b", "a\\b", "../up", "", "a b"])
def test_unsafe_names_refused(key, name):
    from depi.config import from_dict

    with pytest.raises(ValueError) as info:
        from_dict({key: name})
    assert str(info.value) == f"{key}: {name!r} is not a safe name: use letters, digits, '_', '-' and inner dots"


@pytest.mark.parametrize("name", ["paper", "a.b", "v1.2_x-3", "-x", "seeds-paper-protocol"])
def test_safe_names_accepted(name):
    from depi.config import from_dict

    cfg = from_dict({"experiment": name, "compare_with": name})
    assert cfg.experiment == cfg.compare_with == name


@pytest.mark.parametrize(
    "patch, match",
    [
        # Non-finite numbers, in every kind of place.
        ({"action": {"Rf": NAN}}, r"^action\.Rf: .*nan"),
        ({"action": {"Rm": INF}}, r"^action\.Rm: .*inf"),
        ({"twin": {"dt": NAN}}, r"^twin\.dt: .*nan"),
        ({"twin": {"sigma": NAN}}, r"^twin\.sigma: .*nan"),
        ({"twin": {"params": {"f": NAN}}}, r"^twin\.params\.f: .*nan"),
        ({"twin": {"params": {"f": INF}}}, r"^twin\.params\.f: .*inf"),
        ({"model": {"bounds": {"f": [0.0, NAN]}}}, r"^model\.bounds\.f: .*\[0\.0, nan\]"),
        ({"model": {"bounds": {"f": [-INF, 20.0]}}}, r"^model\.bounds\.f: .*\[-inf, 20\.0\]"),
        ({"landscape": {"Rf": [100.0, NAN]}}, r"^landscape\.Rf\[1\]: .*nan"),
        ({"landscape": {"Rm": NAN}}, r"^landscape\.Rm: .*nan"),
        ({"landscape": {"gtol": INF}}, r"^landscape\.gtol: .*inf"),
        ({"landscape": {"action_atol": NAN}}, r"^landscape\.action_atol: .*nan"),
        ({"sampler": {"beta0": NAN}}, r"^sampler\.beta0: .*nan"),
        ({"sampler": {"hmc_step": INF}}, r"^sampler\.hmc_step: .*inf"),
        ({"sampler": {"relax_gtol": NAN}}, r"^sampler\.relax_gtol: .*nan"),
        ({"seeds": {"reached_rmse": INF}}, r"^seeds\.reached_rmse: .*inf"),
        ({"action": {"Rf": 10**400}}, r"^action\.Rf: must be a finite number"),
        # Booleans are not numbers.
        ({"action": {"Rm": True}}, r"^action\.Rm: .*True"),
        ({"run": {"chains": True}}, r"^run\.chains: .*True"),
        ({"model": {"D": True}}, r"^model\.D: .*True"),
        ({"twin": {"params": {"f": True}}}, r"^twin\.params\.f: .*True"),
        ({"twin": {"observed": [0, True]}}, r"^twin\.observed: True"),
        ({"figures": {"components": [False]}}, r"^figures\.components: False"),
        # The model: its name, its D, its parameters and bounds.
        ({"model": {"name": "lorenz63"}}, r"^model\.name: unknown model 'lorenz63' \(known: linear, lorenz96, nakl\)"),
        ({"model": {"D": 3}}, r"^model\.D: lorenz96 needs D >= 4, got 3"),
        ({"model": {"name": "linear", "D": 2}, "twin": {"params": {"p": 1.0}}}, r"^model\.D: linear needs D >= 3, got 2"),
        ({"model": {"bounds": {"f": [5.0, 1.0]}}}, r"^model\.bounds\.f: .*low < high, got \[5\.0, 1\.0\]"),
        ({"model": {"bounds": {"f": [0.0]}}}, r"^model\.bounds\.f: must be \[low, high\], got \[0\.0\]"),
        ({"model": {"bounds": {"g": [0.0, 1.0]}}}, r"^model\.bounds\.g: lorenz96 has no such parameter"),
        ({"twin": {"params": {}}}, r"^twin\.params\.f: missing true value"),
        ({"twin": {"params": {"f": 8.0, "g": 1.0}}}, r"^twin\.params\.g: lorenz96 has no such parameter"),
        ({"twin": {"params": {"f": 25.0}}}, r"^twin\.params\.f: true value 25\.0 is outside its bounds \[0\.0, 20\.0\]"),
        ({"model": {"bounds": {"f": [0.0, 5.0]}}}, r"^twin\.params\.f: true value 8\.17 .*\[0\.0, 5\.0\] \(model\.bounds\)"),
        # Components within 0..D-1.
        ({"figures": {"components": [0, 25]}}, r"^figures\.components: component 25 is outside 0\.\.19 \(model\.D = 20\)"),
        ({"model": {"D": 10}, "twin": {"observed": [0, 3]}}, r"^figures\.components: component 19 is outside 0\.\.9"),
        ({"figures": {"components": [0, 100]}}, r"^figures\.components: 100 is not a component index"),
        ({"figures": {"components": "some"}}, r"^figures\.components: .*'some'"),
        ({"twin": {"observed": [0, 25]}}, r"^twin\.observed: component 25 is outside 0\.\.19"),
        ({"twin": {"observed": [0, 0]}}, r"^twin\.observed: component 0 is listed twice"),
        ({"twin": {"observed": []}}, r"^twin\.observed: no components"),
        ({"twin": {"observed": [-1]}}, r"^twin\.observed: -1 is not a component index"),
        ({"mode": "landscape", "twin": {"observed": list(range(20))},
          "landscape": {"observed_sets": {"2": [0, 25]}}}, r"^landscape\.observed_sets\.2: component 25 is outside 0\.\.19"),
        ({"mode": "landscape"}, r"^landscape\.observed_sets\.6: components \[7, 17\] are not in twin\.observed"),
        ({"mode": "landscape", "landscape": {"observed_sets": {}}}, r"^landscape\.observed_sets: no observed sets"),
        ({"landscape": {"observed_sets": {"5": [0, 3, 7, 10, 13, 17]}}}, r"^landscape\.observed_sets\.5: has 6 components, not 5"),
        ({"landscape": {"observed_sets": {"06": [0, 3, 7, 10, 13, 17]}}}, r"^landscape\.observed_sets\.06: .*'06'"),
        ({"landscape": {"observed_sets": {"2": [0, 0]}}}, r"^landscape\.observed_sets\.2: component 0 is listed twice"),
        # Other cross-field constraints and file-name limits.
        ({"twin": {"obs_until": 90}}, r"^twin\.obs_until: must be an integer in \[0, twin\.m = 80\], got 90"),
        ({"twin": {"m": 10, "obs_until": 11}}, r"^twin\.obs_until: .*twin\.m = 10\], got 11"),
        ({"twin": {"seed": -1}}, r"^twin\.seed: .*-1"),
        ({"run": {"seed": -1}}, r"^run\.seed: .*-1"),
        ({"landscape": {"seed": -1}}, r"^landscape\.seed: .*-1"),
        ({"run": {"chains": 101}}, r"^run\.chains: .*101"),
        ({"run": {"chunks": 10001, "record_sweeps": 20000}}, r"^run\.chunks: .*10001"),
        ({"run": {"chunks": 5, "record_sweeps": 4}}, r"^run\.chunks: 5 chunks of 4 recorded sweeps"),
        ({"run": {"chains": 0}}, r"^run\.chains: .*0"),
        ({"seeds": {"first": 995, "count": 10}}, r"^seeds\.count: .*995 \.\. 1004"),
        ({"landscape": {"batches": 1000, "starts": 2000}}, r"^landscape\.batches: .*1000"),
        ({"landscape": {"batches": 5, "starts": 2}}, r"^landscape\.batches: need 1 <= batches <= starts, got 5 and 2"),
        ({"landscape": {"Rf": [1e-5]}}, r"^landscape\.Rf\[0\]: 1e-05 does not survive the batch file names"),
        ({"landscape": {"Rf": [100.00001]}}, r"^landscape\.Rf\[0\]: 100\.00001 .*'100'"),
        ({"landscape": {"Rf": [100, 100.0]}}, r"^landscape\.Rf\[1\]: 100\.0 is listed twice"),
        ({"landscape": {"Rf": []}}, r"^landscape\.Rf: .*\(\)"),
        ({"action": {"measurement": "cauchy"}}, r"^action\.measurement: .*'cauchy'"),
    ],
)
def test_config_refuses(patch, match):
    from depi.config import from_dict

    with pytest.raises(ValueError, match=match):
        from_dict(patch)


def test_config_accepts_what_the_pipeline_can_run():
    from depi.config import from_dict

    small = from_dict({"model": {"D": 10}, "twin": {"observed": [0, 3]}, "figures": {"components": [0, 9]}})
    assert small.figures.resolve(small.model.D) == [0, 9]
    # Figures are drawn in sampling mode only; the seed ensemble does not need them to fit D.
    assert from_dict({"mode": "seeds", "model": {"D": 10}, "twin": {"observed": [0, 3]}}).model.D == 10
    # YAML's 6: (an integer key) means L = 6, as "6" does.
    sets = from_dict({"landscape": {"observed_sets": {6: [0, 3, 7, 10, 13, 17]}}}).landscape.observed_sets
    assert sets == {"6": (0, 3, 7, 10, 13, 17)}
    # Partial bounds keep the model's defaults for the others; true values on a bound are inside.
    assert from_dict({"model": {"bounds": {"f": [8.17, 9.0]}}}).model.param_bounds == {"f": (8.17, 9.0)}
    assert from_dict({"twin": {"obs_until": 80, "sigma": 0}}).twin.obs_until == 80


def test_shipped_configs_pass():
    """Every config in config/, over config.yaml as Snakemake merges them (and as the
    workflow then replaces the model-specific mappings), passes the checks."""
    from pathlib import Path

    from depi.config import from_dict
    from depi.guard import overlaid

    root = Path(__file__).resolve().parents[1] / "config"
    for path in sorted(root.glob("*.yaml")):
        from_dict(overlaid(root / "config.yaml", [path]))


@pytest.mark.parametrize(
    "patch, ok",
    [
        ({"experiment": ".."}, False),
        ({"experiment": "."}, False),
        ({"experiment": "a..b"}, False),
        ({"experiment": ".x"}, False),
        ({"experiment": "x."}, False),
        ({"experiment": "a/b"}, False),
        ({"compare_with": ".."}, False),
        ({"run": {"chains": 101}}, False),
        ({"figures": {"components": [0, 100]}}, False),
        ({"experiment": "a.b", "compare_with": "v1.2_x-3"}, True),
        ({"compare_with": None}, True),
    ],
)
def test_schema_names_and_limits(patch, ok):
    from pathlib import Path

    from snakemake.exceptions import WorkflowError
    from snakemake.utils import validate

    schema = Path(__file__).resolve().parents[1] / "workflow/schemas/config.schema.yaml"
    if ok:
        validate(dict(patch), str(schema))
    else:
        with pytest.raises(WorkflowError):
            validate(dict(patch), str(schema))


@pytest.mark.parametrize(
    "patch, needle",
    [
        ({"model": {"D": 3}}, "model.D: lorenz96 needs D >= 4, got 3"),
        ({"figures": {"components": [0, 25]}}, "figures.components: component 25 is outside 0..19"),
        ({"action": {"Rf": NAN}}, "action.Rf: must be a finite number, got nan"),
        # The schema leaves the choices of a kernel, a measurement, ... to depi (tests/test_defaults.py).
        ({"sampler": {"kernel": "nuts"}}, "sampler.kernel: must be one of"),
        ({"action": {"measurement": "cauchy"}},
         "action.measurement: must be one of ['gaussian', 'lorentzian'], got 'cauchy'"),
    ],
)
def test_workflow_refuses_at_start(tmp_path, patch, needle):
    """`snakemake -n --configfile bad.yaml` fails before any job, naming the key and the value."""
    import subprocess
    import sys
    from pathlib import Path

    import yaml

    root = Path(__file__).resolve().parents[1]
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump(patch))
    out = subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(root / "Snakefile"), "--directory",
                          str(tmp_path), "--cores", "1", "-n", "--configfile", str(cfg)],
                         capture_output=True, text=True, cwd=root)  # fmt: skip
    text = out.stdout + out.stderr
    assert out.returncode != 0 and needle in text, text[-2000:]
    assert not (tmp_path / "results").exists()
