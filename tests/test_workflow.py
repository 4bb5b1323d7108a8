"""The Snakemake workflow end to end on config/test.yaml, a real SIGKILL and resume,
lint, report, and schema rejection of bad configs."""

import html
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
import zarr
from compare import assert_same_stores, assert_same_summary
from reference import assert_matches_reference
from run_workflow import ROOT, SNAKEMAKE, snakemake


def merged_config(name):
    """config/<name>.yaml over config/config.yaml, as snakemake merges --configfile, as depi sees it."""
    from depi.config import from_dict
    from depi.guard import overlaid

    return from_dict(overlaid(ROOT / "config/config.yaml", [ROOT / f"config/{name}.yaml"]))


def test_outputs(test_run):
    import xarray as xr

    root, seconds = test_run
    cfg = yaml.safe_load((ROOT / "config/test.yaml").read_text())
    summary = json.loads((root / "summary.json").read_text())
    for key in ("f_mean", "f_sd", "rmse_observed", "rmse_unobserved", "coverage_1sigma", "chains",
                "sweeps_recorded", "wall_seconds"):  # fmt: skip
        assert key in summary, key
    assert summary["chains"] == cfg["run"]["chains"] == len(summary["per_chain"])
    assert summary["sweeps_recorded"] == cfg["run"]["chains"] * cfg["run"]["record_sweeps"]
    assert summary["rmse_observed"] < cfg["twin"]["sigma"]  # better than the raw observations
    assert 0 < summary["wall_seconds"] < seconds + 1
    # Convergence diagnostics over the chains' thinned samples.
    n_draws = -(-cfg["run"]["record_sweeps"] // cfg["sampler"]["thin"])
    assert summary["draws_per_chain"] == n_draws
    assert 0 < summary["ess_min"] <= summary["ess_f"] * 10 and summary["rhat_max"] >= summary["rhat_f"] > 0.9
    assert summary["ess_per_s_f"] > 0 and summary["rhat_max_where"]
    assert len(summary["action_level_per_chain"]) == cfg["run"]["chains"]
    assert isinstance(summary["warnings"], list)
    table = (root / "diagnostics.tsv").read_text()
    assert summary["rhat_max_where"] in table and table.count("\n") >= 8 + cfg["run"]["chains"]
    ds = xr.open_zarr(root / "moments.zarr", consolidated=False)
    T = cfg["twin"]["m"] + cfg["twin"]["m_pred"] + 1
    for name in ("mean", "rms", "skewness", "kurtosis"):
        assert ds[name].dims == ("time", "component") and ds[name].shape == (T, cfg["model"]["D"])
    np.testing.assert_allclose(ds["time"].values[[0, -1]], [0.0, 6.0])
    # The prediction window's spread grows (chaos), and it is finite everywhere.
    rms = ds["rms"].values
    assert np.isfinite(rms).all() and rms[-1].mean() > 2 * rms[cfg["twin"]["m"]].mean()
    for a in (0, 19):
        assert (root / "figures" / f"x{a:02d}.png").stat().st_size > 10_000
    for chain in range(cfg["run"]["chains"]):
        log = (root / "logs" / f"chain_{chain:02d}" / "anneal.log").read_text()
        assert "sweeps/s" in log and "beta" in log and "A0" in log
    # What produced it, recorded with it.
    effective = yaml.safe_load((root / "config.yaml").read_text())
    assert summary["config"] == effective and effective["run"] == {**cfg["run"]}
    assert summary["fingerprint"]["action"] == cfg["action"] and summary["fingerprint"]["model"]["source_sha256"]
    moments_attrs = zarr.open_group(root / "moments.zarr", mode="r").attrs
    assert moments_attrs["fingerprint"] == summary["fingerprint"] and moments_attrs["config"] == effective
    # What users rely on is what it was before the engine redesign (tests/data/reference.json).
    assert_matches_reference("test", root)


def test_reported_numbers_recomputed_independently(test_run):
    """f, the unobserved RMSE and the coverage in summary.json, recomputed from the
    stores by other means: f pooled over the chains' own accumulators (the textbook
    formula, not depi's pairwise merge), the errors from moments.zarr and twin.zarr."""
    root, _ = test_run
    cfg = yaml.safe_load((root / "config.yaml").read_text())
    summary = json.loads((root / "summary.json").read_text())
    n, means, m2 = [], [], []
    for chain in range(cfg["run"]["chains"]):
        last = zarr.open_group(root / f"chains/chain_{chain:02d}/chunk_{cfg['run']['chunks'] - 1:04d}.zarr", mode="r")
        n.append(last.attrs["moments_count"])
        means.append(last["moments_mean"][-1])  # the last site is f
        m2.append(last["moments_m2"][-1])
    n, means, m2 = map(np.asarray, (n, means, m2))
    f_mean = (n * means).sum() / n.sum()
    f_var = (m2 + n * (means - f_mean) ** 2).sum() / n.sum()
    assert n.sum() == cfg["run"]["chains"] * cfg["run"]["record_sweeps"]
    assert summary["f_mean"] == pytest.approx(f_mean, rel=1e-12)
    assert summary["f_sd"] == pytest.approx(np.sqrt(f_var), rel=1e-9)
    assert abs(f_mean - cfg["twin"]["params"]["f"]) < 4 * np.sqrt(f_var)  # the truth within 4 sd
    twin = zarr.open_group(root / "twin.zarr", mode="r")
    moments = zarr.open_group(root / "moments.zarr", mode="r")
    m1 = cfg["twin"]["m"] + 1
    mean, rms, truth = moments["mean"][:m1], moments["rms"][:m1], twin["truth"][:m1]
    observed = twin["mask"][...].any(axis=0)
    assert sorted(np.flatnonzero(observed)) == cfg["twin"]["observed"]
    sq = 0.0
    for a in np.flatnonzero(~observed):
        sq += float(((mean[:, a] - truth[:, a]) ** 2).sum())
    rmse_unobserved = np.sqrt(sq / (m1 * (~observed).sum()))
    assert summary["rmse_unobserved"] == pytest.approx(rmse_unobserved, rel=1e-12)
    assert summary["rmse_unobserved"] < 1.0  # the right basin: the unobserved components are recovered
    covered = sum(abs(mean[i, a] - truth[i, a]) <= rms[i, a] for i in range(m1) for a in range(mean.shape[1]))
    assert summary["coverage_1sigma"] == pytest.approx(covered / mean.size, abs=1e-15)
    assert 0.5 < summary["coverage_1sigma"] < 1.0


def test_one_recording_per_chain(test_run):
    import rerun.chunk as rc

    root, _ = test_run
    cfg = merged_config("test")
    total = cfg.total_sweeps
    every = cfg.recording.path_every
    for chain in range(cfg.run.chains):
        path = root / "recordings" / f"chain_{chain:02d}.rrd"
        subprocess.run([str(Path(sys.executable).with_name("rerun")), "rrd", "verify", str(path)], check=True,
                       capture_output=True)  # fmt: skip
        reader = rc.RrdReader(str(path))
        assert [r.recording_id for r in reader.recordings() if r.kind == "recording"] == [f"test-chain{chain:02d}"]
        sweeps, seeding = [], {}
        for chunk in reader.stream():
            if chunk.entity_path == "/paths/x19":
                sweeps += chunk.to_record_batch().to_pydict()["sweep"]
            if chunk.entity_path.startswith("/seeding/log10_action/"):
                batch = chunk.to_record_batch().to_pydict()
                seeding.setdefault(chunk.entity_path, {}).update({k: v for k, v in batch.items() if ":" in k})
                if "seeding" in batch:
                    seeding[chunk.entity_path]["steps"] = batch["seeding"]
        assert sweeps == list(range(every - 1, total, every))  # continuous across the chunks
        # The burn-in's seeding relaxations, each on the seeding timeline, the lowest named the winner.
        relax = json.loads((root / "chains" / f"chain_{chain:02d}" / "summary.json").read_text())["relax_actions"]
        assert sorted(seeding) == [f"/seeding/log10_action/r{r + 1:02d}" for r in range(cfg.sampler.relax_starts)]
        finals = [10 ** s["Scalars:scalars"][-1][0] for s in seeding.values()]
        assert all(s["steps"] == list(range(cfg.sampler.relax_ladder + 2)) for s in seeding.values())
        np.testing.assert_allclose(sorted(finals), relax, rtol=1e-9)
        winner = [s["SeriesLines:names"][0][0] for s in seeding.values() if "lowest" in s["SeriesLines:names"][0][0]]
        assert winner == [f"relaxation {int(np.argmin(finals)) + 1}: lowest A0, the chain starts here"]
    # Built from the checkpoints: no per-job parts exist.
    assert not list(root.glob("chains/**/*.rrd"))


def test_landscape_experiment(tmp_path):
    snakemake(tmp_path, "--cores", "2", "--configfile", str(ROOT / "config/test-landscape.yaml"))
    cfg = yaml.safe_load((ROOT / "config/test-landscape.yaml").read_text())["landscape"]
    records = json.loads((tmp_path / "results/test-landscape/landscape.json").read_text())
    assert {(r["L"], r["Rf"]) for r in records} == {(int(L), float(Rf)) for L in cfg["observed_sets"]
                                                     for Rf in cfg["Rf"]}  # fmt: skip
    for r in records:
        assert r["Rm"] == cfg["Rm"] and len(r["final_actions"]) == cfg["starts"]
        assert 1 <= r["distinct_minima"] <= cfg["starts"] and 0 < r["fraction_at_lowest"] <= 1
        assert r["lowest_action"] == min(r["final_actions"])
    assert (tmp_path / "results/test-landscape/figures/landscape.png").stat().st_size > 10_000
    assert len(list(tmp_path.glob("results/test-landscape/landscape/*.json"))) == len(records) * cfg["batches"]
    assert_matches_reference("test-landscape", tmp_path / "results/test-landscape")


def test_prediction_and_lorentzian_experiments(test_run):
    import xarray as xr

    root, _ = test_run
    workdir = root.parent.parent
    for name in ("test-prediction", "test-lorentzian"):
        snakemake(workdir, "--cores", "2", "--configfile", str(ROOT / f"config/{name}.yaml"))
        cfg = yaml.safe_load((ROOT / f"config/{name}.yaml").read_text())
        summary = json.loads((workdir / f"results/{name}/summary.json").read_text())
        assert summary["sweeps_recorded"] == cfg["run"]["chains"] * cfg["run"]["record_sweeps"]
        ds = xr.open_zarr(workdir / f"results/{name}/moments.zarr", consolidated=False)
        assert ds["mean"].shape == (121, 20) and ds["time"].values[-1] == pytest.approx(6.0)
        assert (workdir / f"results/{name}/figures/x00.png").exists()
        assert_matches_reference(name, workdir / f"results/{name}")
    pred = json.loads((workdir / "results/test-prediction/summary.json").read_text())
    # Sampled through the prediction window: its own error there, and the RK4 forecast's.
    assert pred["prediction_rmse_path_integral"] > 0 and pred["prediction_rms_growth"] > 1
    assert pred["compared_with"]["experiment"] == "test" and pred["compared_with"]["forecast_rmse_ensemble"] > 0
    assert not (workdir / "results/test-prediction/forecast.zarr").exists()  # no RK4 step in this one
    lor = zarr.open_group(workdir / "results/test-lorentzian/chains/chain_00/chunk_0000.zarr", mode="r")
    assert lor.attrs["fingerprint"]["action"]["measurement"] == "lorentzian"


def test_nakl_experiment(tmp_path):
    """The neuron model (config/test-nakl.yaml) end to end: driven by its known current,
    V observed only, per-component Rf; every parameter reported with its truth, each
    state's figure, the forecast over the prediction window with the stimulus."""
    import xarray as xr

    from depi.models import get_model

    snakemake(tmp_path, "--cores", "2", "--configfile", str(ROOT / "config/test-nakl.yaml"))
    root = tmp_path / "results/test-nakl"
    cfg = yaml.safe_load((ROOT / "config/test-nakl.yaml").read_text())
    summary = json.loads((root / "summary.json").read_text())
    for name in get_model("nakl").param_names:
        assert summary[f"{name}_true"] == cfg["twin"]["params"][name]
        assert np.isfinite(summary[f"{name}_mean"]) and summary[f"{name}_sd"] >= 0
    assert summary["config"]["action"]["Rf"] == cfg["action"]["Rf"]
    T = cfg["twin"]["m"] + cfg["twin"]["m_pred"] + 1
    ds = xr.open_zarr(root / "moments.zarr", consolidated=False)
    assert ds["mean"].shape == (T, 4)
    twin = zarr.open_group(str(root / "twin.zarr"), mode="r")
    assert twin["inputs"].shape == (T, 1) and list(twin.attrs["input_names"]) == ["I_inj"]
    for a in range(4):
        assert (root / f"figures/x{a:02d}.png").stat().st_size > 0
    assert isinstance(summary["warnings"], list)
    assert_matches_reference("test-nakl", root)


def test_twin_written_to_csv_and_read_back_gives_identical_moments(test_run, tmp_path):
    """config/test.yaml's twin observations written to CSV and sampled as a user's data
    file: every moment and the forecast bit for bit the same as the twin run's."""
    from depi import datafile

    twin_root, file_dir = test_run[0], tmp_path / "file"
    data = zarr.open_group(str(twin_root / "twin.zarr"), mode="r")
    y, mask = data["y"][...], data["mask"][...]
    steps = int(data.attrs["steps"])
    t = data.attrs["dt"] * np.arange(steps + 1)
    full_y = np.full((steps + 1, y.shape[1]), np.nan)
    full_y[: y.shape[0]] = y
    full_mask = np.zeros_like(full_y, dtype=bool)
    full_mask[: y.shape[0]] = mask
    csv = tmp_path / "observed.csv"
    names = tuple(f"x{a}" for a in range(y.shape[1]))
    datafile.write_csv(csv, t, full_y, full_mask, np.zeros((steps + 1, 0)), component_names=names)
    overlay = yaml.safe_load((ROOT / "config/test.yaml").read_text())
    overlay["data"] = {"observations": str(csv), "m_pred": steps - (y.shape[0] - 1)}
    (tmp_path / "from-file.yaml").write_text(yaml.safe_dump(overlay))
    snakemake(file_dir, "--cores", "2", "--configfile", str(tmp_path / "from-file.yaml"))
    for store in ("moments.zarr", "forecast.zarr", "posterior.zarr"):
        a = zarr.open_group(str(twin_root / store), mode="r")
        b = zarr.open_group(str(file_dir / "results/test" / store), mode="r")
        names = sorted(a.array_keys())
        assert names == sorted(b.array_keys()) and names, store
        for name in names:
            if store == "moments.zarr" and name == "truth":
                continue
            np.testing.assert_array_equal(a[name][...], b[name][...], err_msg=f"{store}/{name}")
    sa = json.loads((twin_root / "summary.json").read_text())
    sb = json.loads((file_dir / "results/test/summary.json").read_text())
    assert sa["f_mean"] == sb["f_mean"] and sa["f_sd"] == sb["f_sd"]
    assert "rmse_unobserved" in sa and "rmse_unobserved" not in sb


def test_second_run_does_nothing(test_run):
    root, _ = test_run
    out = snakemake(root.parent.parent, "--cores", "2", "--configfile", str(ROOT / "config/test.yaml"), "-n")
    assert "Nothing to be done" in out.stdout + out.stderr


def report_front_page(report: Path) -> str:
    """The text of a Snakemake report's front page (the workflow description it embeds as
    a JSON string), without tags."""
    found = re.search(r"var workflow_desc = (\".*?\");\n", report.read_text(errors="replace"))
    assert found, "no workflow description in the report"
    return html.unescape(re.sub(r"\s+", " ", re.sub(r"<[^>]+>", "", json.loads(found.group(1)))))


def check_front_page(page: str, cfg, summary: dict) -> None:
    """The front page names the burn-in and kernel that ran with the config's numbers, not
    the paper's schedule, and lists every warning and the diagnostics of summary.json."""
    s, run = cfg.sampler, cfg.run
    assert (s.burnin, s.kernel) == ("relax", "hmc")  # what config/test.yaml runs, as the checks below assume
    assert f"{run.chains} chains" in page and f"burn-in {s.burnin}, kernel {s.kernel}" in page
    assert f"the lowest of {s.relax_starts} annealed relaxations of A0" in page
    assert f"a ladder of {s.relax_ladder} values of beta from {s.beta0:g} to 1" in page
    assert f"with {s.relax_transitions} HMC transitions at each ({s.hmc_leapfrog} leapfrog steps" in page
    assert f"Warm-up: {s.hmc_warmup:,} hmc transitions at beta = 1" in page
    assert f"Recording: {run.record_sweeps:,} hmc transitions per chain at beta = 1 in {run.chunks} chunks" in page
    assert f"every {s.thin}" in page and "(thin)" in page and f"the trace every {s.trace_stride}" in page
    assert s.hmc_trajectory == 2.4  # config.yaml's integration time, which config/test.yaml inherits
    assert "Hamiltonian Monte Carlo, ceil(2.4 / eps0) leapfrog steps per transition (integration time 2.4)" in page
    assert f"eps0 = {s.hmc_step:g} initially" in page and f"towards acceptance {s.hmc_target_accept:g}" in page
    # Not the paper's schedule, which this config does not run (the old text: "annealed over 200000 sweeps").
    assert "annealed over" not in page and "settled for" not in page and "Annealing" not in page
    for unused in (s.anneal_sweeps, s.settle_sweeps):
        assert str(unused) not in page and f"{unused:,}" not in page
    assert f"Warnings ({len(summary['warnings'])})" in page
    for w in summary["warnings"]:
        assert w in page
    assert f"R-hat, largest {summary['rhat_max']:.4g} {summary['rhat_max_where']}" in page
    assert f"bulk ESS, smallest {summary['ess_min']:.4g} {summary['ess_min_where']}" in page
    for c, acc in enumerate(summary["accept_recorded_per_chain"]):
        assert f"{c} {summary['action_level_per_chain'][c]:.1f} ({summary['action_sd_per_chain'][c]:.1f}) {acc:.3f} " \
               f"{summary['step_ratio_per_chain'][c]:.3f} {summary['ebfmi_per_chain'][c]:.3f}" in page  # fmt: skip


def test_report(test_run):
    root, _ = test_run
    report = root / "report.html"
    snakemake(root.parent.parent, "--configfile", str(ROOT / "config/test.yaml"), "--report", str(report))
    text = report.read_text(errors="replace")
    assert report.stat().st_size > 100_000 and "x19.png" in text and "summary.json" in text
    assert "diagnostics.html" in text and "trace.png" in text
    summary = json.loads((root / "summary.json").read_text())
    check_front_page(report_front_page(report), merged_config("test"), summary)


def test_lint_is_clean():
    out = subprocess.run([*SNAKEMAKE, "--lint", "--configfile", str(ROOT / "config/test.yaml")], cwd=ROOT,
                         capture_output=True, text=True)  # fmt: skip
    assert out.returncode == 0 and "Lints for" not in out.stdout + out.stderr, out.stdout + out.stderr


RESUME_CONFIG = {
    "experiment": "resume",
    # The default kernel (HMC, relaxation-seeded), small: a chunk takes a few seconds.
    "sampler": {"relax_starts": 1, "relax_ladder": 3, "relax_transitions": 10, "hmc_warmup": 200, "thin": 50,
                "end_stride": 50},
    "run": {"record_sweeps": 12_000, "chunks": 3, "chains": 2},
    "twin": {"m_pred": 10},
}


def _wait_for(predicate, timeout, proc):
    t0 = time.time()
    while not predicate():
        if proc.poll() is not None:
            raise AssertionError(f"snakemake ended early: {proc.stdout.read()[-3000:]}")
        if time.time() - t0 > timeout:
            raise AssertionError("timed out waiting")
        time.sleep(0.05)


def test_sigkill_mid_chunk_then_resume_is_bit_identical(tmp_path):
    cfg = tmp_path / "resume.yaml"
    cfg.write_text(yaml.safe_dump(RESUME_CONFIG))
    ref, killed = tmp_path / "ref", tmp_path / "killed"
    snakemake(ref, "--cores", "2", "--configfile", str(cfg))

    cmd = [*SNAKEMAKE, "--directory", str(killed), "--workflow-profile", str(ROOT / "workflow/profiles/default"),
           "--cores", "2", "--configfile", str(cfg)]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)  # fmt: skip
    chains = killed / "results" / "resume" / "chains" / "chain_00"
    log = killed / "results" / "resume" / "logs" / "chain_00" / "chunk_0001.log"
    try:
        _wait_for(lambda: log.exists() and "sweeps" in log.read_text(), 120, proc)
        time.sleep(0.3)
        assert not (chains / "chunk_0001.zarr" / "zarr.json").exists(), "chunk finished before the kill"
        os.killpg(proc.pid, signal.SIGKILL)  # snakemake and its running jobs, like a lost node
    finally:
        proc.wait()
    done_before = {p: p.stat().st_mtime_ns for p in killed.glob("results/resume/chains/*/*.zarr/zarr.json")}
    assert chains / "chunk_0000.zarr" / "zarr.json" in done_before
    assert chains / "chunk_0001.zarr" / "zarr.json" not in done_before

    snakemake(killed, "--cores", "2", "--configfile", str(cfg))  # the documented command, again
    for p, mtime in done_before.items():
        assert p.stat().st_mtime_ns == mtime, f"{p} was recomputed"
    assert not list(killed.glob("results/resume/**/.*tmp-*")), "temporary stores left behind"
    assert_same_stores(ref / "results", killed / "results")  # every array of every store
    assert_same_summary(ref / "results/resume/summary.json", killed / "results/resume/summary.json")


def test_changed_config_refuses_to_continue_old_chain(tmp_path):
    cfg = tmp_path / "a.yaml"
    small = {"experiment": "change", "sampler": {"relax_starts": 1, "relax_ladder": 2, "relax_transitions": 10,
                                         "hmc_warmup": 100},
             "run": {"record_sweeps": 400, "chunks": 2, "chains": 1}, "twin": {"m_pred": 4}}  # fmt: skip
    cfg.write_text(yaml.safe_dump(small))
    snakemake(tmp_path, "--cores", "2", "--configfile", str(cfg), "--until", "anneal")
    small["action"] = {"Rf": 50.0}
    cfg.write_text(yaml.safe_dump(small))
    out = snakemake(tmp_path, "--cores", "2", "--configfile", str(cfg), check=False)
    assert out.returncode != 0  # refused at start, from the experiment's recorded config
    assert "action.Rf: 100.0 then, 50.0 now" in out.stdout + out.stderr
    (tmp_path / "results/change/config.yaml").unlink()  # then the chunk refuses, from the checkpoint's fingerprint
    out = snakemake(tmp_path, "--cores", "2", "--configfile", str(cfg), check=False)
    assert out.returncode != 0
    assert ("anneal.zarr: written under a different configuration (action.Rf changed: action.Rf: 100.0 in the "
            "store, 50.0 expected)") in out.stdout + out.stderr


@pytest.mark.parametrize(
    "patch, needle",
    [
        ({"sampler": {"beta0": 0}}, "beta0"),
        ({"sampler": {"anneal": 5}}, "anneal"),
        ({"action": {"Rm": "eight"}}, "Rm"),
        ({"run": {"chains": 0}}, "chains"),
        ({"color": "red"}, "color"),
        ({"experiment": ".."}, "'..' does not match"),
        ({"experiment": "."}, "'.' does not match"),
        ({"compare_with": "../paper"}, "'../paper' does not match"),
        ({"run": {"chains": 101}}, "101 is greater than the maximum of 100"),
        ({"figures": {"components": [0, 100]}}, "components"),
    ],
)
def test_schema_rejects_bad_config(tmp_path, patch, needle):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump(patch))
    out = snakemake(tmp_path, "--cores", "1", "-n", "--configfile", str(cfg), check=False)
    assert out.returncode != 0
    text = out.stdout + out.stderr
    assert needle in text and ("ValidationError" in text or "WorkflowError" in text), text[-2000:]


def test_default_config_is_the_papers():
    """config.yaml is the paper's experiment (data, action); paper-protocol.yaml is that and
    the paper's sampling protocol, which is also what an omitted key means."""
    from depi.config import from_dict, load

    cfg = load(ROOT / "config/config.yaml")
    proto = load(ROOT / "config/paper-protocol.yaml")
    defaults = from_dict({})
    assert (proto.twin, proto.action, proto.sampler, proto.run) == (defaults.twin, defaults.action,
                                                                    defaults.sampler, defaults.run)  # fmt: skip
    assert (cfg.model, cfg.twin, cfg.action) == (proto.model, proto.twin, proto.action)
    assert (cfg.sampler.kernel, cfg.sampler.burnin, proto.sampler.kernel, proto.sampler.burnin) == (
        "hmc", "relax", "metropolis", "paper")
    assert (cfg.model.D, cfg.twin.m, cfg.twin.dt, cfg.twin.params["f"], cfg.twin.sigma) == (20, 80, 0.05, 8.17, 0.353)
    assert cfg.twin.observed == (0, 3, 5, 8, 10, 13, 15, 18) and cfg.twin.obs_stride == 2
    assert (cfg.action.Rm, cfg.action.Rf, cfg.sampler.beta0) == (8.0, 100.0, 0.01)
    assert (proto.sampler.anneal_sweeps, proto.sampler.settle_sweeps, proto.run.record_sweeps) == (
        200_000, 100_000, 1_200_000)
    assert cfg.twin.m_pred * cfg.twin.dt == pytest.approx(2.0) and cfg.run.chains == proto.run.chains == 4
    # Every value config.yaml writes out is the default (model.bounds: the model's own, written
    # out) but these: depi's way of sampling (its header, README: Sampling), recorded shorter.
    departures = {"sampler.kernel", "sampler.burnin", "sampler.relax_starts", "sampler.thin", "sampler.end_stride",
                  "sampler.trace_stride", "sampler.hmc_trajectory", "sampler.hmc_adaptation", "sampler.hmc_factor_drop",
                  "sampler.relax_splice", "run.record_sweeps",
                  "recording.path_every",
                  "recording.moments_every"}  # fmt: skip
    differ = set()
    for section, values in yaml.safe_load((ROOT / "config/config.yaml").read_text()).items():
        if not isinstance(values, dict):
            differ |= {section} if getattr(cfg, section) != getattr(defaults, section) else set()
            continue
        for key in values:
            ours, default = getattr(getattr(cfg, section), key), getattr(getattr(defaults, section), key)
            if (section, key) == ("model", "bounds"):
                ours, default = cfg.model.param_bounds, defaults.model.param_bounds
            differ |= {f"{section}.{key}"} if ours != default else set()
    assert differ == departures


def test_depi_config_names_bad_keys():
    from depi.config import from_dict

    with pytest.raises(ValueError, match=r"sampler\.beta0: .*0\.0"):
        from_dict({"sampler": {"beta0": 0.0}})
    with pytest.raises(ValueError, match=r"run\.chunks: must be an integer"):
        from_dict({"run": {"chunks": 1.5}})
    with pytest.raises(ValueError, match=r"extra: unknown top-level key"):
        from_dict({"extra": 1})


def test_seed_ensemble(tmp_path):
    """mode seeds: the experiment once per twin data set, and seeds.json / seeds.tsv."""
    import arviz as az

    snakemake(tmp_path, "--cores", "2", "--configfile", str(ROOT / "config/test-seeds.yaml"))
    cfg = merged_config("test-seeds")
    root = tmp_path / "results" / "test-seeds"
    result = json.loads((root / "seeds.json").read_text())
    assert result["total"] == cfg.seeds.count == len(result["seeds"])
    assert result["reached"] == sum(r["reached"] for r in result["seeds"])
    assert [r["seed"] for r in result["seeds"]] == cfg.seeds.ids
    for r in result["seeds"]:
        summary = json.loads((root / f"seed_{r['seed']:03d}" / "summary.json").read_text())
        assert summary["twin_seed"] == r["seed"] and r["f_mean"] == summary["f_mean"]
        draws = az.from_netcdf(root / f"seed_{r['seed']:03d}" / "draws.nc")  # each member's draws in ArviZ
        assert dict(draws.posterior["f"].sizes) == {"chain": cfg.run.chains, "draw": summary["draws_per_chain"]}
        assert float(az.rhat(draws.posterior["f"].values)) == pytest.approx(summary["rhat_f"], rel=1e-12)
        assert r["reached"] == (summary["rmse_unobserved"] < cfg.seeds.reached_rmse)
        for key in ("action_level", "f_sd", "rmse_observed", "coverage_1sigma", "rhat_max", "cpu_seconds"):
            assert np.isfinite(r[key]), key
    # Different data sets: other truth and noise.
    truths = [zarr.open_group(root / f"seed_{s:03d}" / "twin.zarr", mode="r")["truth"][...] for s in cfg.seeds.ids]
    assert not np.allclose(truths[0], truths[1])
    assert_matches_reference("test-seeds", root)
    rows = (root / "seeds.tsv").read_text().splitlines()
    assert rows[0].split("\t")[:2] == ["seed", "reached"] and len(rows) == 1 + cfg.seeds.count
    assert (root / "seeds.html").read_text().count("<tr>") == 1 + cfg.seeds.count
    report = tmp_path / "report.html"
    snakemake(tmp_path, "--configfile", str(ROOT / "config/test-seeds.yaml"), "--report", str(report))
    assert "seeds.html" in report.read_text(errors="replace")
    # Its front page: the ensemble's burn-in and kernel as configured, and each seed's warnings.
    page = report_front_page(report)
    s = cfg.sampler
    assert f"on each of {cfg.seeds.count} twin data sets; {result['reached']} reached" in page
    assert f"the lowest of {s.relax_starts} annealed relaxations" in page
    assert f"Recording: {cfg.run.record_sweeps:,} {s.kernel} transitions per chain" in page
    warnings = [(r["seed"], w) for r in result["seeds"] for w in r["warning_text"]]
    assert f"Warnings ({len(warnings)})" in page and all(f"twin seed {n}: {w}" in page for n, w in warnings)
