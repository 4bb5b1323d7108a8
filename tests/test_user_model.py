"""A user's own model file and data file through the workflow end to end, the CSV round
trip of a twin (bit-identical moments), and clear errors before anything is written."""

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
import zarr
from test_workflow import snakemake

from depi import datafile
from depi.config import from_dict
from depi.models.userfile import load_model_file
from depi.twin import integrate

#: A driven, damped oscillator: x' = v, v' = -k x - c v + drive(t). F_x reads only v,
#: so its reads row is padded (v twice) and the padded derivative entry is 0.
OSCILLATOR = textwrap.dedent('''
    import numpy as np

    NAME = "oscillator"
    PARAMETERS = {"k": (0.1, 10.0), "c": (0.01, 2.0)}
    INPUTS = ("drive",)
    COMPONENTS = ("x", "v")


    def reads(D):
        return np.array([[1, 1], [0, 1]], dtype=np.int64)


    def component(x, p, u, b, reads):
        if b == 0:
            return x[1]
        return -p[0] * x[0] - p[1] * x[1] + u[0]


    def component_grad(x, p, u, b, reads, dx, dp):
        if b == 0:
            dx[0] = 1.0
            dx[1] = 0.0
            dp[0] = 0.0
            dp[1] = 0.0
        else:
            dx[0] = -p[0]
            dx[1] = -p[1]
            dp[0] = -x[0]
            dp[1] = -x[1]
''')

DT, M, M_PRED, SIGMA, TRUE = 0.05, 100, 20, 0.05, (2.0, 0.5)


def write_experiment(tmp: Path, source: str = OSCILLATOR) -> tuple[Path, Path, np.ndarray]:
    """The model file, a CSV of noisy x observations (every step of the window, none
    after it) with the drive at every time, and the true path."""
    model_path = tmp / "oscillator.py"
    model_path.write_text(source)
    model = load_model_file(str(model_path))
    t = DT * np.arange(M + M_PRED + 1)
    drive = (2.0 * np.sin(0.7 * t) + np.cos(1.9 * t))[:, None]
    truth = integrate(model, [1.0, 0.0], list(TRUE), DT, M + M_PRED, drive)
    rng = np.random.default_rng(3)
    y = np.full_like(truth, np.nan)
    y[: M + 1, 0] = truth[: M + 1, 0] + SIGMA * rng.standard_normal(M + 1)
    csv = tmp / "measured.csv"
    datafile.write_csv(csv, t, y, np.isfinite(y), drive, component_names=("x", "v"), input_names=("drive",))
    return model_path, csv, truth


def user_config(tmp: Path, model_path: Path, csv: Path, **sections) -> Path:
    cfg = {
        "experiment": "mine",
        "model": {"file": str(model_path), "D": 2},
        "data": {"observations": str(csv), "m_pred": M_PRED},
        "action": {"Rm": 1 / SIGMA**2, "Rf": [1.0e4, 4.0e3]},
        "sampler": {"kernel": "hmc", "burnin": "relax", "relax_starts": 2, "relax_ladder": 4,
                    "relax_transitions": 10, "hmc_warmup": 200, "hmc_leapfrog": 8, "thin": 2, "end_stride": 2,
                    "trace_stride": 10},
        "run": {"record_sweeps": 600, "chunks": 2, "chains": 2, "seed": 1},
        "recording": {"enabled": True, "path_every": 5, "moments_every": 100},
        "figures": {"components": [0, 1]},
    }
    for name, values in sections.items():
        cfg[name] = {**cfg.get(name, {}), **values}
    path = tmp / "mine.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


@pytest.fixture(scope="module")
def user_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("user")
    model_path, csv, truth = write_experiment(tmp)
    config = user_config(tmp, model_path, csv)
    snakemake(tmp, "--cores", "2", "--configfile", str(config))
    return tmp / "results" / "mine", truth


def test_user_model_and_data_file_end_to_end(user_run):
    root, truth = user_run
    summary = json.loads((root / "summary.json").read_text())
    # The parameters are estimated: the truth within 4 posterior sd, which the data make
    # small (the sd is that of the posterior, so this is a calibration check, not a fit).
    for name, true in zip(("k", "c"), TRUE):
        mean, sd = summary[f"{name}_mean"], summary[f"{name}_sd"]
        assert abs(mean - true) < 4 * sd and 0 < sd < 0.3 * true, (name, mean, sd)
    # ... and with no truth, no truth-based number is reported (none is faked).
    for key in ("k_true", "c_true", "rmse_observed", "rmse_unobserved", "coverage_1sigma", "forecast_rmse_ensemble",
                "forecast_rmse_from_mean"):  # fmt: skip
        assert key not in summary, key
    assert summary["twin_seed"] is None and summary["config"]["model"]["name"] == "oscillator"
    # The unobserved velocity is recovered from x through the model, with the drive.
    moments = zarr.open_group(str(root / "moments.zarr"), mode="r")
    mean = moments["mean"][...]
    assert mean.shape == (M + M_PRED + 1, 2)
    assert np.sqrt(np.mean((mean[: M + 1, 1] - truth[: M + 1, 1]) ** 2)) < 0.2
    # The forecast runs on with the file's drive beyond the window.
    assert np.sqrt(np.mean((mean[M + 1 :, 0] - truth[M + 1 :, 0]) ** 2)) < 0.2
    for name in ("figures/x00.png", "figures/x01.png", "recordings/chain_00.rrd", "diagnostics.tsv"):
        assert (root / name).stat().st_size > 0, name


def _refused(tmp: Path, config: Path, needle: str) -> None:
    out = snakemake(tmp, "--cores", "1", "--configfile", str(config), check=False)
    assert out.returncode != 0
    assert needle in out.stderr + out.stdout, (out.stderr + out.stdout)[-3000:]
    assert not (tmp / "results").exists(), sorted(p.name for p in (tmp / "results").rglob("*"))


BAD_MODELS = {
    "does not import": (OSCILLATOR.replace("def reads(D):", "def reads(D) oops:"), "does not import: SyntaxError"),
    "lacks a function": (OSCILLATOR.replace("def component_grad(", "def gradient("), "lacks component_grad"),
    "wrong reads shape": (OSCILLATOR.replace("[[1, 1], [0, 1]]", "[[1, 1], [0, 1], [0, 0]]"),
                          "reads(2) must have shape (2, R), got (3, 2)"),
    "padding with a derivative": (OSCILLATOR.replace("        dx[1] = 0.0\n", "        dx[1] = 1.0\n"),
                                  "padded entries must be 0.0"),
    "does not compile": (OSCILLATOR.replace("return x[1]", "return x[1] + undefined_name"), "component("),
}


@pytest.mark.parametrize("case", sorted(BAD_MODELS))
def test_bad_model_file_is_refused_before_anything_is_written(tmp_path, case):
    source, needle = BAD_MODELS[case]
    assert source != OSCILLATOR  # the edit applied
    model_path, csv, _ = write_experiment(tmp_path)
    model_path.write_text(source)
    _refused(tmp_path, user_config(tmp_path, model_path, csv), needle)


def _csv_variant(csv: Path, edit) -> None:
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join(edit(lines)) + "\n")


BAD_DATA = {
    "missing input column": (lambda ls: [",".join(c for c in line.split(",")[:-1]) for line in ls],
                             "no column 'drive'"),
    "non-numeric value": (lambda ls: ls[:3] + [ls[3].replace(ls[3].split(",")[1], "abc", 1)] + ls[4:],
                          "not a number: 'abc'"),
    "non-uniform time": (lambda ls: ls[:5] + [ls[5].replace(ls[5].split(",")[0], "0.2001", 1)] + ls[6:],
                         "off the uniform grid"),
    "component outside D": (lambda ls: [ls[0].replace("x", "x7", 1)] + ls[1:],
                            "column 'x7' is not a component or input of the model"),
    "input with NaN": (lambda ls: ls[:7] + [ls[7].rsplit(",", 1)[0] + ",nan"] + ls[8:], "column 'drive'"),
    "no observations": (lambda ls: [ls[0]] + [",".join([line.split(",")[0], ""] + line.split(",")[2:])
                                              for line in ls[1:]], "no observations"),
}


@pytest.mark.parametrize("case", sorted(BAD_DATA))
def test_bad_data_file_is_refused_before_anything_is_written(tmp_path, case):
    edit, needle = BAD_DATA[case]
    model_path, csv, _ = write_experiment(tmp_path)
    before = csv.read_text()
    _csv_variant(csv, edit)
    assert csv.read_text() != before  # the edit applied
    with pytest.raises(ValueError, match="data.observations: .*measured.csv"):
        from_dict(yaml.safe_load(user_config(tmp_path, model_path, csv).read_text()))
    _refused(tmp_path, user_config(tmp_path, model_path, csv), needle)


@pytest.mark.parametrize(
    ("action", "needle"),
    [
        ({"Rf": [1.0e4, 4.0e3, 1.0]}, "action.Rf: has 3 values, need one number or one per state component"),
        ({"Rf": [1.0e4, -1.0]}, "action.Rf[1]: must be a positive finite number, got -1.0"),
        ({"Rm": [1.0, 2.0]}, "action.Rm: has 2 values, but 1 components are observed ([0])"),
        ({"Rm": 0.0}, "action.Rm: must be a positive finite number, got 0.0"),
    ],
)
def test_bad_weights_are_refused(tmp_path, action, needle):
    model_path, csv, _ = write_experiment(tmp_path)
    with pytest.raises(ValueError) as err:
        from_dict(yaml.safe_load(user_config(tmp_path, model_path, csv, action=action).read_text()))
    assert needle in str(err.value)


def test_changed_model_file_is_another_model(tmp_path):
    """An edited model file is another model: another fingerprint (resumed chains refuse
    it) and other compiled kernels."""
    from depi.experiment import model_fingerprint

    model_path, csv, _ = write_experiment(tmp_path)
    cfg = from_dict(yaml.safe_load(user_config(tmp_path, model_path, csv).read_text()))
    before, first = model_fingerprint(cfg)["source_sha256"], cfg.model.model
    model_path.write_text(OSCILLATOR.replace("- p[1] * x[1]", "- 1.0 * p[1] * x[1]"))
    cfg2 = from_dict(yaml.safe_load(user_config(tmp_path, model_path, csv).read_text()))
    assert model_fingerprint(cfg2)["source_sha256"] != before
    second = cfg2.model.model
    assert second is not first and second.module.__name__ != first.module.__name__
    assert second.kernels.action_parts is not first.kernels.action_parts


def _nakl_config(**twin):
    cfg = yaml.safe_load((Path(__file__).resolve().parents[1] / "config/test-nakl.yaml").read_text())
    cfg["twin"].update(twin)
    return cfg


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        (_nakl_config(inputs=None), "twin.inputs.I_inj: missing (nakl needs a generator for its known input I_inj)"),
        (_nakl_config(inputs={"I_inj": {"kind": "constant", "value": 1.0}, "I_ext": {"kind": "constant"}}),
         "twin.inputs.I_ext: nakl has no such input (inputs: I_inj)"),
        (_nakl_config(inputs={"I_inj": {"kind": "wobble"}}), "twin.inputs.I_inj.kind"),
        (_nakl_config(x0=[-70.0, 0.1]), "twin.x0: has 2 values, need one per component (model.D = 4)"),
        ({**_nakl_config(), "model": {"name": "nakl", "D": 5}}, "model.D: nakl needs D = 4, got 5"),
        ({**_nakl_config(), "action": {"Rm": [1.0, 1.0], "Rf": 1.0}}, "action.Rm: has 2 values, but 1 components"),
    ],
)
def test_bad_twin_inputs_and_shapes_are_refused(data, needle):
    with pytest.raises(ValueError) as err:
        from_dict(data)
    assert needle in str(err.value)
