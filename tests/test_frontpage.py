"""The report's front page (depi.frontpage) says what ran: each burn-in and kernel with
the config's own numbers, every warning verbatim, the diagnostics; valid reStructuredText
after Snakemake's Jinja pass."""

from __future__ import annotations

import dataclasses
import html
import re

import jinja2
import pytest
from docutils.core import publish_parts

from depi import frontpage
from depi.config import from_dict
from depi.kernels import KERNELS

SUMMARY = {
    "warnings": ["R-hat 1.234 > 1.01 at x03(n=7): the chains disagree; do not trust these moments",
                 "hmc: E-BFMI [0.12] in chain(s) [1] (below 0.3): *odd* `chars` {{ not_jinja }} x_a(n) |grad|"],
    "rhat_max": 1.234, "rhat_max_where": "x03(n=7)", "ess_min": 12.5, "ess_min_where": "x11(n=2)",
    "ess_tail_min": 9.75, "ess_tail_min_where": "f", "rhat_f": 1.02, "ess_f": 40.0, "ess_per_s_f": 3.5,
    "rhat_action": 1.003, "draws_per_chain": 50,
    "action_level_per_chain": [901.25, 907.5], "action_sd_per_chain": [20.0, 21.0],
    "accept_recorded_per_chain": [0.61, 0.79], "step_ratio_per_chain": [0.55, 0.875], "ebfmi_per_chain": [0.9, 0.12],
}  # fmt: skip


# Snakemake appends a link target for every report item (its report's rst_links).
LINKS = "\n".join(f".. _{name}: javascript:app.showResultInfo('{name}')"
                   for name in ("summary.json", "diagnostics.html", "seeds.html"))  # fmt: skip


def rendered(rst: str) -> str:
    """The page as Snakemake makes it: Jinja (as its report does), docutils to HTML, then
    the text without tags."""
    env = jinja2.Environment(trim_blocks=True, lstrip_blocks=True)
    body = publish_parts(env.from_string(rst + "\n" + LINKS + "\n").render(), writer="html",
                         settings_overrides={"report_level": 2})["html_body"]  # fmt: skip
    assert "system-message" not in body, body  # docutils found no error in the rst
    return html.unescape(re.sub(r"\s+", " ", re.sub(r"<[^>]+>", "", body)))


def cfg_with(**sampler):
    return from_dict({"sampler": sampler, "run": {"record_sweeps": 6000, "chains": 3, "chunks": 2}})


def test_paper_burnin_with_metropolis_names_its_schedule():
    cfg = cfg_with(burnin="paper", kernel="metropolis", anneal_sweeps=2000, settle_sweeps=1500, beta0=0.02,
                   adapt_every=50, target_accept=0.35, initial_step=0.25, thin=20)  # fmt: skip
    page = rendered(frontpage.front_page(cfg, SUMMARY))
    assert "Annealing (burnin: paper): 2,000 metropolis sweeps, beta growing geometrically from 0.02 to 1" in page
    assert "Settling: 1,500 metropolis sweeps at beta = 1" in page
    assert "Recording: 6,000 metropolis sweeps per chain at beta = 1 in 2 chunks; every 20th path kept" in page
    assert "3 chains" in page and "burn-in paper, kernel metropolis" in page
    assert "single-site Metropolis" in page and "initial 0.25, adapted every 50 sweeps" in page
    assert "towards acceptance 0.35" in page
    assert "Seeding" not in page and "Warm-up" not in page and "leapfrog" not in page


def test_relax_burnin_with_metropolis_seeds_then_settles():
    cfg = cfg_with(burnin="relax", kernel="metropolis", relax_starts=5, relax_ladder=7, relax_transitions=3,
                   settle_sweeps=900, anneal_sweeps=2000, hmc_leapfrog=4)  # fmt: skip
    page = rendered(frontpage.front_page(cfg, SUMMARY))
    assert "the lowest of 5 annealed relaxations of A0" in page and "a ladder of 7 values of beta from 0.01 to 1" in page
    assert "with 3 HMC transitions at each (4 leapfrog steps" in page
    assert "Settling: 900 metropolis sweeps at beta = 1" in page
    assert "Annealing" not in page and "2,000" not in page  # anneal_sweeps is not used with burnin relax
    assert "Warm-up" not in page


@pytest.mark.parametrize("kernel", ["hmc", "mala"])
def test_relax_burnin_with_a_gradient_kernel_warms_up(kernel):
    cfg = cfg_with(burnin="relax", kernel=kernel, relax_starts=2, relax_ladder=4, relax_transitions=0,
                   relax_method="gn", relax_gtol=0.05, hmc_warmup=250, hmc_leapfrog=6, hmc_step=0.15,
                   hmc_jitter=0.1, hmc_adapt_every=25, hmc_target_accept=0.7, settle_sweeps=100000)  # fmt: skip
    page = rendered(frontpage.front_page(cfg, SUMMARY))
    assert "with a damped Gauss-Newton relaxation at each, then damped Gauss-Newton to |grad A0| < 0.05" in page
    assert f"Warm-up: 250 {kernel} transitions at beta = 1" in page
    assert f"Recording: 6,000 {kernel} transitions per chain" in page
    assert "Settling" not in page and "100,000" not in page  # settle_sweeps is not used here
    leapfrog = 6 if kernel == "hmc" else 1
    assert f"{leapfrog} leapfrog step" in page and ("Hamiltonian Monte Carlo" in page) == (kernel == "hmc")
    assert "eps0 = 0.15 initially, drawn in eps0 (1 +- 0.1)" in page and "every 25 transitions" in page
    assert "towards acceptance 0.7" in page and "One transition counts as one sweep" in page
    assert "dual averaging" not in page
    dual = rendered(frontpage.front_page(dataclasses.replace(cfg, sampler=dataclasses.replace(
        cfg.sampler, hmc_adaptation="dual-averaging")), SUMMARY))
    assert "adapted after every transition of the warm-up by dual averaging" in dual
    assert "every 25 transitions of the warm-up" not in dual  # hmc_adapt_every is the seeding's there


def test_an_integration_time_is_worded_as_such_and_mala_keeps_one_step():
    cfg = cfg_with(burnin="relax", kernel="hmc", hmc_leapfrog=6, hmc_trajectory=2.5)
    page = rendered(frontpage.front_page(cfg, SUMMARY))
    assert "Hamiltonian Monte Carlo, ceil(2.5 / eps0) leapfrog steps per transition (integration time 2.5)" in page
    assert "with 50 HMC transitions at each (6 leapfrog steps" in page  # the seeding keeps hmc_leapfrog
    page = rendered(frontpage.front_page(cfg_with(burnin="relax", kernel="mala", hmc_trajectory=2.5), SUMMARY))
    assert "one leapfrog step), 1 leapfrog step per transition" in page and "ceil(" not in page


def test_no_warm_up_phase_without_warm_up_transitions():
    page = rendered(frontpage.front_page(cfg_with(burnin="relax", kernel="hmc", hmc_warmup=0), SUMMARY))
    assert "Warm-up" not in page and "Recording: 6,000 hmc transitions" in page


def test_every_warning_verbatim_and_the_diagnostics():
    page = rendered(frontpage.front_page(cfg_with(kernel="hmc", burnin="relax"), SUMMARY))
    assert "Warnings (2)" in page
    for w in SUMMARY["warnings"]:
        assert w in page  # markup characters and Jinja braces survive as text
    assert "R-hat, largest 1.234 x03(n=7)" in page and "bulk ESS, smallest 12.5 x11(n=2)" in page
    assert "f: R-hat / bulk ESS / ESS per s 1.02 / 40 / 3.5" in page
    assert "1 907.5 (21.0) 0.790 0.875 0.120" in page  # chain 1: level, acceptance, step ratio, E-BFMI


def test_no_warnings_says_so_and_metropolis_has_no_gradient_checks():
    summary = {**SUMMARY, "warnings": [], "step_ratio_per_chain": None, "ebfmi_per_chain": None}
    summary = {k: v for k, v in summary.items() if v is not None}
    page = rendered(frontpage.front_page(cfg_with(kernel="metropolis"), summary))
    assert "Warnings (0)" in page and "None:" in page
    assert "0 901.2 (20.0) 0.610 n/a n/a" in page


def test_seed_ensemble_page_lists_each_seeds_warnings():
    cfg = from_dict({"mode": "seeds", "seeds": {"count": 2, "first": 4}})
    seeds = {"total": 2, "reached": 1, "seeds": [{"seed": 4, "warning_text": []},
                                                 {"seed": 5, "warning_text": SUMMARY["warnings"][:1]}]}  # fmt: skip
    page = rendered(frontpage.seeds_front_page(cfg, seeds))
    assert "twin data (seeds 4 .. 5)" in page and "on each of 2 twin data sets; 1 reached" in page
    assert "Warnings (1)" in page and f"twin seed 5: {SUMMARY['warnings'][0]}" in page
    assert "Annealing (burnin: paper): 200,000 metropolis sweeps" in page  # the defaults: the paper's protocol


def test_every_kernel_describes_itself():
    settings = cfg_with().sampler
    for name, k in KERNELS.items():
        assert isinstance(k.describe(settings), str) and k.describe(settings), name
