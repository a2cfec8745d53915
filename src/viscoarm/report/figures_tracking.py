"""Figures of the out-of-distribution gate, the held-out benchmark and the best-tracking study.

Same conventions as :mod:`viscoarm.report.figures` (Agg backend, units on the axes, tracking
errors in mrad).
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .figures import LINKS  # noqa: E402


def fig_gate_example(runs: dict, gate, example: dict):
    """Tracking error [mrad] of the base model, the raw and the gated learner on one held-out
    reach (``runs``: ``{"base", "raw", "gated": Run}``) and the gate applied (n, 2)."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.2), sharex=True,
                             gridspec_kw={"height_ratios": [2, 2, 1]})
    base_label = ("mechanical model" if example["base"] == "mechanical"
                  else "no feedforward")
    styles = {"base": ("0.6", "-", base_label, 3.0),
              "raw": ("tab:red", "--", "learner, no gate", 1.2),
              "gated": ("tab:blue", "-", "learner, gated", 1.2)}
    for j in range(2):
        ax = axes[j]
        for key in ("base", "raw", "gated"):
            r = runs[key]
            c, ls, lab, lw = styles[key]
            rm = r.rmse()[j] * 1e3
            ax.plot(r.t, (r.ref[:, j] - r.q[:, j]) * 1e3, color=c, ls=ls, lw=lw,
                    label=f"{lab} (RMSE {rm:.2f} mrad)")
        ax.set_ylabel(f"error {LINKS[j]}\n[mrad]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    t = runs["gated"].t
    g = np.asarray(gate, float)
    axes[2].plot(t, g[:, 0], label=LINKS[0])
    axes[2].plot(t, g[:, 1], ls="--", label=LINKS[1])
    axes[2].set_ylim(-0.05, 1.05)
    axes[2].set_ylabel("gate [-]")
    axes[2].set_xlabel("time [s]")
    axes[2].grid(alpha=0.3)
    axes[2].legend(fontsize=8)
    fig.suptitle(f"The gate at work: {example['learner']} on held-out {example['trajectory']}",
                 fontsize=11)
    fig.tight_layout()
    return fig


def fig_heldout(summary: list, summary_raw: list):
    """Per learner: share of held-out cases better than the mechanical model on both links, and
    the worst ratio to it, gated and without the gate."""
    names = [s["learner"] for s in summary]
    raw = {s["learner"]: s for s in summary_raw}
    y = np.arange(len(names))
    fig, axes = plt.subplots(1, 2, figsize=(10, 0.45 * len(names) + 1.6), sharey=True)
    axes[0].barh(y - 0.2, [100 * s["beats_mechanical"] for s in summary], 0.4, label="gated")
    axes[0].barh(y + 0.2, [100 * raw[n]["beats_mechanical"] for n in names], 0.4,
                 color="tab:red", alpha=0.6, label="no gate")
    axes[0].axvline(90, color="k", ls=":", lw=1)
    axes[0].set_xlabel("held-out cases better than the mechanical model [%]")
    axes[1].barh(y - 0.2, [s["worst_ratio_mechanical"] for s in summary], 0.4, label="gated")
    axes[1].barh(y + 0.2, [raw[n]["worst_ratio_mechanical"] for n in names], 0.4,
                 color="tab:red", alpha=0.6, label="no gate")
    axes[1].axvline(1.0, color="k", lw=1)
    axes[1].axvline(1.1, color="k", ls=":", lw=1)
    axes[1].set_xlabel("worst RMSE ratio to the mechanical model [-]")
    axes[0].set_yticks(y, names, fontsize=8)
    axes[0].invert_yaxis()
    for ax in axes:
        ax.grid(alpha=0.3, axis="x")
        ax.legend(fontsize=8)
    fig.suptitle("Held-out benchmark: each learner against the mechanical model", fontsize=11)
    fig.tight_layout()
    return fig


def fig_best_tracking(run, floor, step1: list):
    """The best configuration's tracking error [mrad] within +-3 floors on the default reach,
    and the best score of each feedforward in the search's first step."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for j in range(2):
        ax = axes[j]
        f = floor[j] * 1e3
        ax.fill_between(run.t, -f, f, color="0.85", label=f"+- floor ({f:.2f} mrad)")
        ax.plot(run.t, (run.ref[:, j] - run.q[:, j]) * 1e3, lw=1,
                label=f"RMSE {run.rmse()[j] * 1e3:.2f} mrad")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"error {LINKS[j]} [mrad]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    best = {}
    for r in step1:
        if r["feedforward"] not in best or r["score"] < best[r["feedforward"]]:
            best[r["feedforward"]] = r["score"]
    names = sorted(best, key=best.get)
    axes[2].barh(np.arange(len(names)), [best[n] for n in names])
    axes[2].set_yticks(np.arange(len(names)), names, fontsize=7)
    axes[2].invert_yaxis()
    axes[2].axvline(5, color="k", ls=":", lw=1)
    axes[2].set_xlim(0, min(60.0, 1.05 * max(best.values())))
    axes[2].set_xlabel("search step 1: best max RMSE / floor [-]")
    axes[2].grid(alpha=0.3, axis="x")
    fig.suptitle("Best tracking of the building blocks against the encoder floor", fontsize=11)
    fig.tight_layout()
    return fig
