"""The ``depi run`` command on the tiny config: end to end, resumable, clear config errors."""

import json
import shutil
from pathlib import Path

import pytest
import yaml

from depi import config, storage
from depi.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_run_end_to_end_and_resume(tmp_path):
    cfg_path = ROOT / "config" / "test.yaml"
    assert main(["run", "--config", str(cfg_path), "--results", str(tmp_path), "--jobs", "1"]) == 0
    root = tmp_path / "test"
    summary = json.loads((root / "summary.json").read_text())
    cfg = config.load(cfg_path)
    assert summary["sweeps_recorded"] == cfg.run.chains * cfg.run.record_sweeps
    assert summary["rmse_observed"] < 0.353  # better than the raw observations
    moments = storage.load_moments(root / "moments.zarr")
    assert moments["mean"].shape == (cfg.twin.m + cfg.twin.m_pred + 1, cfg.model.D)
    assert (root / "figures" / "x19.png").stat().st_size > 10_000
    before = storage.load_moments(root / "moments.zarr")

    # Lose the last chunk of chain 1 and the reduced results: the rerun recomputes only that.
    last = sorted((root / "chains" / "chain_01").iterdir())[-1]
    shutil.rmtree(last)
    (root / "moments.zarr").rename(tmp_path / "old_moments.zarr")
    mtimes = {p: p.stat().st_mtime_ns for p in (root / "chains").glob("*/*.zarr")}
    assert main(["run", "--config", str(cfg_path), "--results", str(tmp_path), "--jobs", "1"]) == 0
    assert all(p.stat().st_mtime_ns == t for p, t in mtimes.items())
    assert last.exists()
    after = storage.load_moments(root / "moments.zarr")
    for name in ("mean", "rms", "skewness", "kurtosis"):
        assert (after[name] == before[name]).all(), name


@pytest.mark.parametrize(
    "patch, match",
    [
        ({"sampler": {"beta0": 0.0}}, r"sampler\.beta0: .*0\.0"),
        ({"sampler": {"anneal": 5}}, r"sampler\.anneal: unknown key"),
        ({"action": {"Rm": "eight"}}, r"action\.Rm: must be a number, got 'eight'"),
        ({"run": {"chunks": 1.5}}, r"run\.chunks: must be an integer"),
        ({"extra": 1}, r"extra: unknown top-level key"),
    ],
)
def test_bad_config_names_the_key(patch, match, tmp_path):
    data = yaml.safe_load((ROOT / "config" / "test.yaml").read_text())
    for section, values in patch.items():
        if isinstance(values, dict):
            data.setdefault(section, {}).update(values)
        else:
            data[section] = values
    with pytest.raises(ValueError, match=match):
        config.from_dict(data)


def test_default_config_is_the_papers():
    cfg = config.load(ROOT / "config" / "config.yaml")
    defaults = config.from_dict({})
    assert (cfg.twin, cfg.action, cfg.sampler, cfg.run) == (defaults.twin, defaults.action, defaults.sampler,
                                                            defaults.run)  # fmt: skip
    assert (cfg.model.D, cfg.twin.m, cfg.twin.dt, cfg.twin.params["f"], cfg.twin.sigma) == (20, 80, 0.05, 8.17, 0.353)
    assert cfg.twin.observed == (0, 3, 5, 8, 10, 13, 15, 18) and cfg.twin.obs_stride == 2
    assert (cfg.action.Rm, cfg.action.Rf, cfg.sampler.beta0) == (8.0, 100.0, 0.01)
    assert (cfg.sampler.anneal_sweeps, cfg.sampler.settle_sweeps, cfg.run.record_sweeps) == (200_000, 100_000, 1_200_000)
    assert cfg.twin.m_pred * cfg.twin.dt == pytest.approx(2.0)
