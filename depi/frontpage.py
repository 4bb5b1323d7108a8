"""The Snakemake report's front page (reStructuredText): what ran and what it found.

Written by the ``summarize`` step beside ``summary.json`` (``front_page.rst``) and, for
a seed ensemble, by the ``seeds`` step; the Snakefile's ``report:`` points at it once it
exists (``workflow/report/workflow.rst`` until then). Everything in it comes from the
config that ran and its summary, nothing from the paper's defaults:

- what ran: the model and data, then each chain's phases as :func:`depi.schedule.phases`
  lays them out (the seeding relaxations with their numbers, annealing, settling,
  warm-up, recording), the recording kernel's settings (its ``describe``), thinning;
- the warnings of ``summary.json``, every one, verbatim;
- the diagnostics: worst R-hat and ESS and where, each parameter's, R-hat of A0 over
  the chains, and per chain its action level and the kernel checks (recorded
  acceptance, adapted step, E-BFMI) against their limits (:mod:`depi.diagnostics`).

The text goes through Jinja before docutils (Snakemake renders report text as a
template), so the generated part is wrapped in a raw block.
"""

from __future__ import annotations

import math

from depi.config import ExperimentConfig
from depi.diagnostics import ACCEPT_TOLERANCE, EBFMI_MIN, RHAT_MAX, STEP_COLLAPSE
from depi.kernels import KERNELS
from depi.schedule import phases, splices

RELAX_METHODS = {"lbfgs": "L-BFGS-B", "gn": "damped Gauss-Newton"}
_RST_SPECIAL = "\\*`_|[]<>"


def text(s) -> str:
    """Plain text, safe in reStructuredText (markup characters escaped)."""
    return "".join(f"\\{c}" if c in _RST_SPECIAL else c for c in str(s))


def _num(v, fmt: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:,}" if isinstance(v, int) and not isinstance(v, bool) else format(float(v), fmt)


def _unit(kernel: str) -> str:
    """What one step of a kernel is called: a gradient kernel's are transitions."""
    return "transitions" if KERNELS[kernel].PRECONDITIONED else "sweeps"


def _ordinal(n: int) -> str:
    return "every" if n == 1 else f"every {n}{'th' if 10 <= n % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(n % 10, 'th')}"


def problem_text(cfg: ExperimentConfig, twin_seeds: str | None = None) -> str:
    """The model, the data and the action, in a paragraph (``twin_seeds``: the twin
    seeds in words, where there are several)."""
    model = cfg.model.model
    if cfg.data.observations is None:
        t = cfg.twin
        data = (f"twin data ({twin_seeds or f'seed {t.seed}'}): components {list(t.observed)} observed {_ordinal(t.obs_stride)} step "
                f"with noise sd {t.sigma:g}")  # fmt: skip
    else:
        data = f"observations from {cfg.data.observations}"
    a = cfg.action
    return text(f"Experiment {cfg.experiment}: model {model.name} with D = {cfg.model.D}, m = {cfg.m} steps of "
                f"dt = {cfg.twin.dt:g} and {cfg.m_pred} prediction steps; {data}; Rm = {a.Rm}, Rf = {a.Rf}, "
                f"{a.measurement} measurement term.")  # fmt: skip


def phase_items(cfg: ExperimentConfig) -> list[str]:
    """One line per phase of every chain, numbers from the config (burn-in seeding first)."""
    s = cfg.sampler
    items = []
    if s.burnin == "relax":
        method = RELAX_METHODS.get(s.relax_method, s.relax_method)
        step = (f"{s.relax_transitions} HMC transitions at each ({s.hmc_leapfrog} leapfrog steps, step from "
                f"{s.hmc_step:g} adapting every {s.hmc_adapt_every} towards acceptance {s.hmc_target_accept:g})"
                if s.relax_transitions > 0 else f"a {method} relaxation at each")  # fmt: skip
        items.append(("Seeding (burnin: relax)", f"the chain starts from the lowest of {s.relax_starts} annealed "
                      f"relaxations of A0 from random paths; each climbs a ladder of {s.relax_ladder} values of "
                      f"beta from {s.beta0:g} to 1 (Rf -> beta Rf) with {step}, then {method} to |grad A0| < "
                      f"{s.relax_gtol:g}"
                      + (f"; and one more from the relaxations spliced on tiles of "
                         f"{f'{s.relax_splice_rows} rows by ' if s.relax_splice_rows else ''}{s.relax_splice} "
                         f"components (each from the relaxation lowest there), if lower"
                         if splices(cfg.model.D, s) else "")))  # fmt: skip
    for p in phases(s):
        unit = _unit(p.kernel)
        if p.stop is None:
            chunks = cfg.run.chunks
            items.append(("Recording", f"{cfg.run.record_sweeps:,} {p.kernel} {unit} per chain at beta = 1 in "
                          f"{chunks} chunk{'s' if chunks != 1 else ''}; {_ordinal(s.thin)} path kept as a sample "
                          f"(thin), {_ordinal(s.end_stride)} end state for the forecast (end_stride), the trace "
                          f"{_ordinal(s.trace_stride)} (trace_stride)"))  # fmt: skip
        elif p.name == "annealing":
            items.append(("Annealing (burnin: paper)", f"{p.stop - p.start:,} {p.kernel} {unit}, beta growing "
                          f"geometrically from {p.beta0:g} to 1 (Rf -> beta Rf), step sizes adapting"))  # fmt: skip
        elif p.name == "settling":
            items.append(("Settling", f"{p.stop - p.start:,} {p.kernel} {unit} at beta = 1, step sizes adapting"))
        else:
            items.append((p.name.capitalize(), f"{p.stop - p.start:,} {p.kernel} {unit} at beta = 1, the step "
                          "adapting (not recorded)"))  # fmt: skip
    return [f"- **{text(name)}**: {text(what)}." for name, what in items]


def run_text(cfg: ExperimentConfig) -> str:
    """What ran: the chains, their phases and the recording kernel."""
    s = cfg.sampler
    chains = cfg.run.chains
    lines = [text(f"{chains} chain{'s' if chains != 1 else ''} (seeds spawned from run.seed = {cfg.run.seed}), "
                  f"burn-in {s.burnin}, kernel {s.kernel}; each chain ran:"), ""]  # fmt: skip
    lines += phase_items(cfg)
    lines += ["", f"Recording kernel, {text(s.kernel)}: {text(KERNELS[s.kernel].describe(s))}."]
    if KERNELS[s.kernel].PRECONDITIONED:
        lines += ["", "One transition counts as one sweep in every count and stride."]
    return "\n".join(lines)


def warnings_text(warnings: list[str]) -> str:
    if not warnings:
        return "None: R-hat, the chains' action levels and the kernel checks are within their limits."
    return "\n".join(f"- {text(w)}" for w in warnings)


def _table(rows: list[tuple], header: tuple) -> list[str]:
    out = [".. list-table::", "   :header-rows: 1", ""]
    for row in [header, *rows]:
        out.append(f"   * - {text(row[0])}")
        out += [f"     - {text(c)}".rstrip() for c in row[1:]]
    return out


def diagnostics_text(summary: dict, param_names) -> str:
    """The convergence diagnostics and the kernel checks of ``summary`` as tables."""
    rows = []
    for label, key, where in (("R-hat, largest", "rhat_max", "rhat_max_where"),
                              ("bulk ESS, smallest", "ess_min", "ess_min_where"),
                              ("tail ESS, smallest", "ess_tail_min", "ess_tail_min_where")):  # fmt: skip
        if key in summary:
            rows.append((label, _num(summary[key]), summary.get(where, "")))
    for name in param_names:
        if f"rhat_{name}" in summary:
            rows.append((f"{name}: R-hat / bulk ESS / ESS per s", f"{_num(summary[f'rhat_{name}'])} / "
                         f"{_num(summary[f'ess_{name}'])} / {_num(summary.get(f'ess_per_s_{name}'))}", ""))  # fmt: skip
    if "rhat_action" in summary:
        rows.append(("R-hat of A0 over the chains", _num(summary["rhat_action"]), "different basins above "
                     f"{RHAT_MAX:g}"))  # fmt: skip
    if "draws_per_chain" in summary:
        rows.append(("thinned draws per chain", _num(summary["draws_per_chain"]), ""))
    out = [f"Rank-normalised split R-hat (warned above {RHAT_MAX:g}) and bulk and tail ESS (arviz) over every path "
           "value and parameter, on the thinned samples of every chain:", ""]  # fmt: skip
    out += _table(rows, ("quantity", "value", "where")) if rows else ["No R-hat or ESS (see the warnings)."]
    levels = summary.get("action_level_per_chain", [])
    sds = summary.get("action_sd_per_chain", [])
    acc = summary.get("accept_recorded_per_chain", [])
    ratio = summary.get("step_ratio_per_chain")
    bfmi = summary.get("ebfmi_per_chain")
    chains = [(str(c), f"{_num(levels[c], '.1f')} ({_num(sds[c], '.1f')})" if c < len(sds) else "",
               _num(acc[c], ".3f") if c < len(acc) else "-",
               _num(ratio[c], ".3f") if ratio else "n/a", _num(bfmi[c], ".3f") if bfmi else "n/a")
              for c in range(len(levels))]  # fmt: skip
    out += ["", f"Kernel checks per chain, while recording: acceptance (warned more than {ACCEPT_TOLERANCE:g} from the "
            f"target), adapted step / initial step (collapsed below {STEP_COLLAPSE:g}; gradient kernels), E-BFMI "
            f"(warned below {EBFMI_MIN:g}; gradient kernels):", ""]  # fmt: skip
    out += _table(chains, ("chain", "action level (sd)", "acceptance", "step / initial", "E-BFMI"))
    return "\n".join(out)


def _section(title: str, body: str) -> str:
    return f"{title}\n{'-' * len(title)}\n\n{body}\n"


def front_page(cfg: ExperimentConfig, summary: dict) -> str:
    """The front page of a sampling experiment's report, from its config and summary.json."""
    params = cfg.model.model.param_names
    warnings = summary.get("warnings", [])
    body = "\n".join([
        "depi: path-integral estimation of the states and parameters of a chaotic model (Quinn & Abarbanel).",
        problem_text(cfg), "",
        _section("What ran", run_text(cfg)),
        _section(f"Warnings ({len(warnings)})", warnings_text(warnings)),
        _section("Diagnostics", diagnostics_text(summary, params)),
        "Details: summary.json_ and diagnostics.html_ (category Summary).",
    ])  # fmt: skip
    return "{% raw %}\n" + body + "\n{% endraw %}\n"


def seeds_front_page(cfg: ExperimentConfig, seeds: dict) -> str:
    """The front page of a seed ensemble's report, from its config and seeds.json."""
    records = seeds.get("seeds", [])
    lines = [f"- twin seed {r['seed']}: {text(w)}" for r in records for w in r.get("warning_text", [])]
    n = len(lines)
    body = "\n".join([
        "depi: path-integral estimation of the states and parameters of a chaotic model (Quinn & Abarbanel).",
        problem_text(cfg, f"seeds {cfg.seeds.first} .. {cfg.seeds.first + cfg.seeds.count - 1}"), "",
        text(f"Seed ensemble: the experiment on each of {seeds.get('total', len(records))} twin data sets; "
             f"{seeds.get('reached')} reached the right basin (unobserved RMSE below {cfg.seeds.reached_rmse:g})."),
        "",
        _section("What ran", run_text(cfg)),
        _section(f"Warnings ({n})", "\n".join(lines) if lines else warnings_text([])),
        "Per seed its R-hat, ESS and warnings: seeds.html_ (category Seeds).",
    ])  # fmt: skip
    return "{% raw %}\n" + body + "\n{% endraw %}\n"
