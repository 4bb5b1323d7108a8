"""The benchmarks still run: the README's figures come from them, and a benchmark that no
longer runs cannot re-measure a claim (two had broken silently: bench_jax_gradient on the
potential's renamed parameter key, bench_band_order on the HMC state's new field).

Every script must answer ``--help`` (its imports and arguments), and the quick ones run
at a tiny size as a user would, each ending in the one JSON line it documents. The NUTS
baseline's own check against depi's action is tests/test_nuts_baseline.py."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = sorted((ROOT / "benchmarks").glob("bench_*.py"))


def run(script: str, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args], capture_output=True,
                          text=True, timeout=timeout, env=env, cwd=ROOT)  # fmt: skip


def last_json(proc: subprocess.CompletedProcess) -> dict:
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_there_are_benchmarks():
    assert len(BENCHMARKS) >= 15, BENCHMARKS


@pytest.mark.parametrize("script", [p.name for p in BENCHMARKS])
def test_every_benchmark_answers_help(script):
    proc = run(script, "--help", timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "usage:" in proc.stdout


#: (script, its arguments at a tiny size, keys its last JSON line must have)
TINY = [
    ("bench_band_order.py", ("--cells", "20x80"), ("cells",)),
    ("bench_diagnostics.py", ("--values", "100", "--chains", "2", "--draws", "200", "--arviz-values", "10"),
     ("bit_identical", "speedup")),
    ("bench_sampler.py", ("--scale", "0.001"), ("sweeps_per_s", "by_D")),
    ("bench_relax.py", ("--starts", "1"), ("lbfgs_Rf100",)),
    ("bench_seeding.py", ("--seeds", "1", "--starts", "2"), ("1",)),
    ("bench_blocks.py", ("--cells", "20x80", "--warmup", "10", "--record", "10"), ("cells",)),
    ("bench_splice.py", ("--D", "40", "--m", "10", "--starts", "2", "--seeds", "1"),
     ("cells", "in_truth_basin", "best_relaxation_in_truth_basin")),
    ("bench_divergences.py", ("--experiment", "paper", "--seeds", "0", "--record", "20",
                              "--variant", "short:hmc_warmup=20,hmc_integrator=split"), ("experiment", "short")),
    ("bench_whitened.py", ("--config", "config/test.yaml", "--m", "20", "--warmup", "20", "--record", "30", "--ranks",
                           "1", "3"), ("eigenvalues", "noise_edge", "pc_ess", "residual_ess_min_1_10_50")),
]  # fmt: skip


@pytest.mark.parametrize("script, args, keys", TINY, ids=[t[0] for t in TINY])
def test_a_tiny_run_ends_in_its_json_line(script, args, keys):
    out = last_json(run(script, *args))
    assert set(keys) <= set(out), (keys, sorted(out))


def test_the_scaling_benchmark_fits_its_exponents_and_reports_the_cell():
    out = last_json(run("bench_scaling.py", "--D", "20", "--m", "80", "--warmup", "20", "--record", "20",
                        "--seed-max", "0", "--cell-seconds", "0"))  # fmt: skip
    assert {"cost_exponent_m", "cost_exponent_D"} <= set(out)
    (cell,) = out["cells"]
    assert (cell["D"], cell["m"], cell["recorded"]) == (20, 80, 20)
    assert cell["seconds"] > 0


def test_scaling_runs_the_block_kernel():
    """``--kernel blocks``: the cell is the time-block kernel's chain (its own state, two
    blocks of the 81 rows at most, the factor's kept offsets recorded)."""
    out = last_json(run("bench_scaling.py", "--kernel", "blocks", "--D", "20", "--m", "80", "--warmup", "20",
                        "--record", "20", "--seed-max", "0", "--cell-seconds", "0"))  # fmt: skip
    (cell,) = out["cells"]
    assert out["kernel"] == cell["kernel"] == "blocks" and cell["recorded"] == 20
    assert cell["factor_offsets_per_row"] == cell["band_width"] == 29 and cell["leapfrog_steps"] >= 1


def test_the_ess_benchmark_runs_the_block_kernel_beside_hmc():
    """``bench_ess.py --kernels hmc blocks``: a row for each of depi's kernels, from the same
    start, each with its own leapfrog count (the block kernel's includes its parameters' move)."""
    out = last_json(run("bench_ess.py", "--experiment", "lorentzian", "--scale", "0.002", "--no-nuts",
                        "--kernels", "hmc", "blocks"))  # fmt: skip
    assert out["experiment"] == "lorentzian" and {"hmc", "blocks"} <= set(out), out
    for name in ("hmc", "blocks"):
        assert out[name]["us_per_leapfrog"] > 0 and out[name]["ess_per_s_worst"] > 0, out[name]


def test_f_given_the_path_is_narrower_than_its_marginal():
    (row,) = last_json(run("bench_gibbs_f.py", "--cells", "20x80"))["cells"]
    # The paper's window: the Laplace sd of f is the paper's 0.09 (PAPER.md, Figure 2: f = 8.25 +- 0.09).
    assert abs(row["sd_marginal"] - 0.09) < 0.01, row
    assert 0 < row["ratio"] < 1 and 0 < row["ess_per_sweep"] < 1, row
    for env in row["corr_envelope"].values():  # a correlation: 1 at lag 0, falling with the lag
        assert abs(env["0"] - 1.0) < 1e-9 and env["40"] < env["5"] < env["2"] <= 1.0, env


def test_a_benchmark_refuses_a_run_it_cannot_summarise():
    proc = run("bench_prediction_hmc.py", "--chains", "1", timeout=120)
    assert proc.returncode == 2 and "--chains >= 2" in proc.stderr, proc.stderr
    assert "--chains 1" in proc.stderr, proc.stderr
    proc = run("bench_blocks.py", "--partitions", "1", timeout=120)
    assert proc.returncode == 2 and "--partitions 1" in proc.stderr, proc.stderr


def test_the_block_prototypes_partitions_cover_every_row_once():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_blocks import partitions

    for m1, L, k in ((81, 80, 2), (81, 80, 4), (321, 80, 4), (1281, 80, 3), (5, 80, 2)):
        parts = partitions(m1, L, k)
        assert len(parts) == k
        starts = set()
        for part in parts:
            rows = [n for a, b in part for n in range(a, b)]
            assert rows == list(range(m1)), (m1, L, k, part)  # in order, each row once
            assert all(b - a <= L for a, b in part)
            starts.add(tuple(a for a, _ in part))
        assert len(starts) == (k if m1 > L else 1)  # the partitions differ (one block: all the same)


def test_the_coordinates_gradient_matches_finite_differences():
    # m = 2000: at short windows the minimum relaxed from the truth lies on a parameter's
    # bound, where the check refuses to start (the next test).
    out = last_json(run("bench_nakl_coordinates.py", "--check", "--m", "2000"))
    assert out["gradient_relative_error"] < 1e-3


def test_the_coordinates_check_names_a_start_on_a_bound():
    proc = run("bench_nakl_coordinates.py", "--check", "--m", "1000")
    assert proc.returncode != 0
    assert "U is infinite at the start" in proc.stderr and "bounds" in proc.stderr, proc.stderr[-2000:]


def test_the_solves_benchmark_times_the_gapped_factor_beside_the_whole_band():
    """At D = 60 config.yaml's hmc_factor_drop leaves a gap in the band (about offsets 25 ..
    35 of 68); the benchmark times its solves and transitions beside the whole band's."""
    out = last_json(run("bench_solves.py", "--D", "60", "--m", "20", "--transitions", "2", "--reps", "1"))
    (_, near), (far, w) = out["kept_offsets_gapped"]
    assert w == 68 and 0 < near < far - 1 < w, out["kept_offsets_gapped"]
    assert out["kept_offsets_float64"] == [[0, w], [w + 1, w]]
    for k in ("float64", "float32", "default"):
        assert out[f"transitions_{k}"]["seconds_per_transition"] > 0
    assert out["speedup_over_whole_band"] > 0
