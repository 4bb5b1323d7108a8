"""Figures like the paper's Figures 2 and 3. Functions draw on Axes they are given."""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes


def plot_estimate(ax: Axes, t, mean, rms, truth=None, obs_t=None, obs_y=None, t_end=None, label="x") -> None:
    """Conditional mean (green) with +-RMS band (red), truth (black), observations (blue)."""
    ax.fill_between(t, mean - rms, mean + rms, color="tab:red", alpha=0.3, lw=0, label="mean ± RMS")
    ax.plot(t, mean, color="tab:green", lw=1.5, label="conditional mean")
    if truth is not None:
        ax.plot(t[: len(truth)], truth[: len(t)], color="black", lw=1.0, label="truth")
    if obs_t is not None and len(obs_t):
        ax.plot(obs_t, obs_y, "o", color="tab:blue", ms=3, label="observations")
    if t_end is not None:
        ax.axvline(t_end, color="grey", ls="--", lw=1)
    ax.set_xlabel("t")
    ax.set_ylabel(label)
    ax.legend(loc="best", fontsize="small")


def plot_shape(ax: Axes, t, skewness, kurtosis, t_end=None) -> None:
    """Skewness (blue) and excess kurtosis (red) against time."""
    ax.plot(t, skewness, color="tab:blue", label="skewness")
    ax.plot(t, kurtosis, color="tab:red", label="kurtosis")
    ax.axhline(0.0, color="grey", lw=0.5)
    if t_end is not None:
        ax.axvline(t_end, color="grey", ls="--", lw=1)
    ax.set_xlabel("t")
    ax.legend(loc="best", fontsize="small")


def component_figure(moments: dict, twin, a: int):
    """A two-panel figure for component ``a``: estimate and (skewness, kurtosis)."""
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
    t = moments["time"]
    t_end = t[int(moments.get("observed_until", int(moments["assimilation_steps"]) - 1))]
    mask = twin.obs.mask[:, a]
    plot_estimate(left, t, moments["mean"][:, a], moments["rms"][:, a], twin.truth[: len(t), a],
                  twin.obs.t[mask], twin.obs.y[mask, a], t_end, label=f"x_{a}")  # fmt: skip
    plot_shape(right, t, moments["skewness"][:, a], moments["kurtosis"][:, a], t_end)
    observed = "observed" if mask.any() else "unobserved"
    fig.suptitle(f"x_{a} ({observed})")
    return fig


def plot_landscape(ax: Axes, records: list[dict], title: str) -> None:
    """Sorted final actions A0(X_final) of the relaxations, one curve per L."""
    for r in sorted(records, key=lambda r: r["L"]):
        a = np.sort(r["final_actions"])
        ax.semilogy(np.arange(1, a.size + 1), a, "o-", ms=3, lw=1,
                    label=f"L = {r['L']}: {r['distinct_minima']} minima, {100 * r['fraction_at_lowest']:.0f}% at lowest")
    ax.set_xlabel("relaxation (sorted by final action)")
    ax.set_ylabel("A0(X_final)")
    ax.set_title(title)
    ax.legend(fontsize="small")
