"""The workflow through a real single-node Slurm: bit-identical to the local run, a
cancelled sampling job is retried, and chains fan out as parallel jobs.

Skipped where Slurm cannot be started (not root, packages missing) -- but not in CI
(CI=true), where a skip would hide a missing install step, so there it fails.
"""

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
import zarr

from slurm import Cluster, unavailable_reason

ROOT = Path(__file__).resolve().parents[1]
REASON = unavailable_reason()
if REASON and os.environ.get("CI") == "true":
    raise RuntimeError(f"CI must run the Slurm tests, but: {REASON}")
pytestmark = pytest.mark.skipif(REASON is not None, reason=REASON or "")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("slurm"))
    try:
        c.start()
        yield c
    finally:
        c.stop()


def profile(tmp_path: Path) -> Path:
    """The shipped Slurm profile, with this test cluster's numbers."""
    cfg = yaml.safe_load((ROOT / "workflow/profiles/slurm/config.yaml").read_text())
    cfg.update({"jobs": 8, "latency-wait": 5, "slurm-init-seconds-before-status-checks": 2, "retries": 2})
    out = tmp_path / "profile"
    out.mkdir()
    (out / "config.yaml").write_text(yaml.safe_dump(cfg))
    return out


def run(workdir, config, *extra, env=None, check=True):
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"), "--directory", str(workdir),
           "--workflow-profile", str(ROOT / "workflow/profiles/default"), "--configfile", str(config), *extra]  # fmt: skip
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env)
    if check and out.returncode != 0:
        raise AssertionError(f"snakemake failed:\n{out.stdout[-3000:]}\n{out.stderr[-6000:]}")
    return out, time.perf_counter() - t0


def same_results(a: Path, b: Path, experiment: str) -> None:
    ga = zarr.open_group(a / f"results/{experiment}/moments.zarr", mode="r")
    gb = zarr.open_group(b / f"results/{experiment}/moments.zarr", mode="r")
    for name in ("mean", "rms", "skewness", "kurtosis"):
        np.testing.assert_array_equal(ga[name][...], gb[name][...], err_msg=name)
    sa = json.loads((a / f"results/{experiment}/summary.json").read_text())
    sb = json.loads((b / f"results/{experiment}/summary.json").read_text())
    assert (sa["f_mean"], sa["f_sd"]) == (sb["f_mean"], sb["f_sd"])


def test_slurm_run_is_bit_identical_to_local(cluster, tmp_path):
    config = ROOT / "config/test.yaml"
    local, t_local = run(tmp_path / "local", config, "--cores", "2")
    slurm, t_slurm = run(tmp_path / "slurm", config, "--profile", str(profile(tmp_path)), env=cluster.env)
    assert "slurm" in (slurm.stdout + slurm.stderr).lower()
    same_results(tmp_path / "local", tmp_path / "slurm", "test")
    print(f"test config: local --cores 2 {t_local:.1f} s, through Slurm {t_slurm:.1f} s")


def test_cancelled_chunk_is_retried_and_chains_fan_out(cluster, tmp_path):
    """8 chains on the 2-core node: jobs queue and run two at a time; one sampling-chunk
    job is scancelled while it runs; the workflow resubmits it and the results equal the
    local run's."""
    cfg = yaml.safe_load((ROOT / "config/test.yaml").read_text())
    cfg["run"].update({"chains": 8, "record_sweeps": 6_000, "chunks": 2})  # HMC transitions: ~3 s a chunk
    cfg["experiment"] = "fanout"
    cfg["recording"]["enabled"] = False  # fewer jobs: this test is about scheduling
    config = tmp_path / "fanout.yaml"
    config.write_text(yaml.safe_dump(cfg))
    _, t_local = run(tmp_path / "local", config, "--cores", "2")

    seen = {"max_running": 0, "max_pending": 0, "cancelled": None}
    stop = threading.Event()

    def watch():
        while not stop.is_set():
            jobs = cluster.squeue()
            running = [j for j in jobs if j[1] == "RUNNING"]
            seen["max_running"] = max(seen["max_running"], len(running))
            seen["max_pending"] = max(seen["max_pending"], sum(j[1] == "PENDING" for j in jobs))
            if seen["cancelled"] is None:
                for job_id, _, comment in running:
                    if "rule_chunk" in comment:
                        time.sleep(1.0)  # let it get into its sweeps
                        cluster.scancel(job_id)
                        seen["cancelled"] = (job_id, comment)
                        break
            time.sleep(0.2)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        out, t_slurm = run(tmp_path / "slurm", config, "--profile", str(profile(tmp_path)), env=cluster.env)
    finally:
        stop.set()
        watcher.join()
    assert seen["cancelled"] is not None, "no chunk job was seen running"
    log = out.stdout + out.stderr
    assert "CANCELLED" in log or "cancel" in log.lower(), log[-3000:]
    assert seen["max_running"] <= 2 and seen["max_pending"] >= 2, seen
    same_results(tmp_path / "local", tmp_path / "slurm", "fanout")
    print(f"8 chains: local --cores 2 {t_local:.1f} s, through Slurm {t_slurm:.1f} s; queue {seen}")
