"""Rerun recordings read back with rerun's own reader."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rc
from conftest import random_problem

from depi import recording
from depi.sampler import SamplerSettings, init_state, sample

RERUN = str(Path(sys.executable).with_name("rerun"))


def read(path):
    """{entity: [(sweep or None, record batch row dict)]} and the recordings' ids."""
    reader = rc.RrdReader(str(path))
    ids = [(r.application_id, r.recording_id) for r in reader.recordings() if r.kind == "recording"]
    rows = {}
    for chunk in reader.stream():
        batch = chunk.to_record_batch().to_pydict()
        n = len(next(iter(batch.values())))
        for i in range(n):
            rows.setdefault(chunk.entity_path, []).append({k: v[i] for k, v in batch.items()})
    return ids, rows


@pytest.fixture(scope="module")
def chain():
    problem = random_problem("lorenz96", 6, 8, 3, Rf=30.0)
    problem.obs.mask[:, 5] = False  # one unobserved component
    cfg = SamplerSettings(anneal_sweeps=200, settle_sweeps=100, thin=50, trace_stride=10)
    start = init_state(problem, cfg, 7)
    state = start.copy()
    first = sample(problem, cfg, state, 300, snapshot_every=25, moments_every=40)
    second = sample(problem, cfg, state, 200, snapshot_every=25, moments_every=40)
    return problem, cfg, start, first, second


def test_recording_content(chain, tmp_path):
    problem, cfg, start, first, second = chain
    path = tmp_path / "anneal.rrd"
    truth = np.zeros((problem.m + 1, problem.D))
    recording.write(path, experiment="exp", chain=3, obs=problem.obs, truth=truth, traces=[first],
                    param_names=problem.model.param_names)  # fmt: skip
    ids, rows = read(path)
    assert ids == [("depi", "exp-chain03")]
    for a in range(problem.D):
        assert f"/paths/x{a:02d}" in rows and f"/truth/x{a:02d}" in rows
    for name in ("action", "action_measurement", "action_model", "beta", "accept/overall", "accept/observed",
                 "accept/unobserved", "accept/parameters", "params/f"):  # fmt: skip
        entity = f"/scalars/{name}"
        assert [r["sweep"] for r in rows[entity]] == list(range(9, 300, 10)), entity
    assert "/obs/x05" not in rows  # never observed
    snaps = rows["/paths/x02"]
    assert [r["sweep"] for r in snaps] == list(range(24, 300, 25))  # 12 snapshots, every 25 sweeps
    # Before recording starts (burn-in = 300 sweeps) there is no running mean yet.
    assert "/mean/x00" not in rows
    np.testing.assert_array_equal([r["Scalars:scalars"][0] for r in rows["/scalars/beta"]], first.beta)


def test_logged_path_equals_the_chain_state_it_was_logged_from(chain, tmp_path):
    problem, cfg, start, first, second = chain
    path = tmp_path / "chunk.rrd"
    recording.write(path, experiment="exp", chain=3, obs=problem.obs, truth=None, traces=[second],
                    param_names=problem.model.param_names)  # fmt: skip
    _, rows = read(path)
    row = rows["/paths/x04"][3]
    sweep = row["sweep"]
    assert sweep == 399
    # Run an independent copy of the chain to exactly that sweep and compare.
    state = start.copy()
    sample(problem, cfg, state, sweep + 1)
    strip = np.array(row["LineStrips2D:strips"][0])
    np.testing.assert_array_equal(strip[:, 0], np.arange(problem.m + 1, dtype=np.float32))  # time steps
    np.testing.assert_array_equal(-strip[:, 1], state.path[:, 4].astype(np.float32))
    # The running mean and band during recording: every 40 recorded sweeps.
    assert [r["sweep"] for r in rows["/mean/x04"]] == [339, 379, 419, 459, 499]
    assert len(rows["/band/x04/lower"]) == len(rows["/band/x04/upper"]) == 5


def test_a_chains_traces_make_one_continuous_recording(chain, tmp_path):
    """The chain's recording is written from its jobs' traces in order (as the workflow's
    chain_recording job does from the checkpoints): one recording, one continuous timeline."""
    problem, cfg, start, first, second = chain
    path = tmp_path / "chain_00.rrd"
    recording.write(path, experiment="exp", chain=0, obs=problem.obs, truth=None, traces=[first, second],
                    param_names=problem.model.param_names)  # fmt: skip
    ids, rows = read(path)
    assert ids == [("depi", "exp-chain00")]
    assert [r["sweep"] for r in rows["/paths/x00"]] == list(range(24, 500, 25))
    assert [r["sweep"] for r in rows["/scalars/action"]] == list(range(9, 500, 10))
    subprocess.run([RERUN, "rrd", "verify", str(path)], check=True, capture_output=True)


def test_interrupted_write_leaves_no_recording(chain, tmp_path, monkeypatch):
    problem, cfg, start, first, second = chain

    def boom(*args, **kwargs):
        raise RuntimeError("killed")

    monkeypatch.setattr(recording, "_scalars", boom)
    with pytest.raises(OSError, match=r"writing the recording .*x.rrd failed: RuntimeError: killed"):
        recording.write(tmp_path / "x.rrd", experiment="e", chain=0, obs=problem.obs, truth=None, traces=[first],
                        param_names=("f",))  # fmt: skip
    assert list(tmp_path.iterdir()) == []
