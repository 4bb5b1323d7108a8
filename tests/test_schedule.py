"""The schedule: the phases every burn-in and kernel goes through, computed once."""

import pytest

from depi.kernels import KERNELS
from depi.schedule import SamplerSettings, estimated_seconds, phases


def table(settings):
    return [(p.name, p.kernel, p.start, p.stop, p.adapt) for p in phases(settings)]


def test_phases_of_every_burnin_and_kernel():
    common = dict(anneal_sweeps=30, settle_sweeps=20, hmc_warmup=10)
    assert table(SamplerSettings(**common)) == [
        ("annealing", "metropolis", 0, 30, True), ("settling", "metropolis", 30, 50, True),
        ("recording", "metropolis", 50, None, False)]  # fmt: skip
    for k in ("hmc", "mala"):
        assert table(SamplerSettings(kernel=k, **common)) == [
            ("annealing", "metropolis", 0, 30, True), ("settling", "metropolis", 30, 50, True),
            ("warm-up", k, 50, 60, True), ("recording", k, 60, None, False)]  # fmt: skip
        assert table(SamplerSettings(kernel=k, burnin="relax", **common)) == [
            ("warm-up", k, 0, 10, True), ("recording", k, 10, None, False)]  # fmt: skip
    assert table(SamplerSettings(burnin="relax", **common)) == [
        ("settling", "metropolis", 0, 20, True), ("recording", "metropolis", 20, None, False)]  # fmt: skip
    # Empty phases are left out; burnin_sweeps is where recording starts.
    s = SamplerSettings(kernel="hmc", anneal_sweeps=0, settle_sweeps=0, hmc_warmup=0)
    assert table(s) == [("recording", "hmc", 0, None, False)] and s.burnin_sweeps == 0


def test_beta_follows_the_phases():
    s = SamplerSettings(kernel="hmc", beta0=0.01, anneal_sweeps=101, settle_sweeps=10, hmc_warmup=5)
    assert s.beta(0) == pytest.approx(0.01) and s.beta(50) == pytest.approx(0.1)
    assert [s.beta(i) for i in (100, 101, 110, 111, 115, 10**6)] == [1.0] * 6
    assert s.phase_at(111).name == "warm-up" and s.phase_at(116).name == "recording"


def test_runtime_estimate_prices_each_phase_by_its_kernel():
    s = SamplerSettings(kernel="hmc", anneal_sweeps=100, settle_sweeps=50, hmc_warmup=10, hmc_leapfrog=4)
    met = KERNELS["metropolis"].transition_seconds(s, 1000, 20)
    hmc = KERNELS["hmc"].transition_seconds(s, 1000, 20)
    assert hmc == pytest.approx(4 * KERNELS["mala"].transition_seconds(s, 1000, 20))
    assert estimated_seconds(s, 1000, 0, 150, 20) == pytest.approx(150 * met)
    assert estimated_seconds(s, 1000, 140, 200, 20) == pytest.approx(10 * met + 50 * hmc)
    # Recorded Metropolis sweeps cost Metropolis sweeps (not leapfrog steps).
    m = SamplerSettings(anneal_sweeps=10, settle_sweeps=0)
    assert estimated_seconds(m, 1000, 10, 1010, 20) == pytest.approx(1000 * met)


def test_runtime_estimate_of_a_gradient_kernel_grows_with_the_band():
    # The two band solves of a leapfrog step cost about N x 2D: measured (bench_scaling,
    # m = 80) 67 ns per value and step at D = 20 and 1,000 at D = 200, so a per-value rate
    # alone underestimated D = 200 about twelvefold (Slurm would kill the job).
    s = SamplerSettings(kernel="hmc", hmc_leapfrog=8)
    per_step = [KERNELS["hmc"].transition_seconds(s, 81 * D, D) / 8 / (81 * D) * 1e9 for D in (20, 200)]
    assert 67 <= per_step[0] <= 3 * 67 and 1000 <= per_step[1] <= 3 * 1000, per_step
    relax = SamplerSettings(kernel="hmc", burnin="relax", relax_starts=1, relax_ladder=20, relax_transitions=50)
    # One seeding relaxation at D = 200, m = 80 measured 163 s (bench_scaling).
    assert 163 <= estimated_seconds(relax, 81 * 200, 0, 0, 200) <= 3 * 163
