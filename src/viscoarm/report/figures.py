"""Figures of the reproduce study, numbered as in the paper where the paper has them.

Every function returns a matplotlib ``Figure`` (Agg backend, never shown); :func:`save_png`
writes it. Axes carry units; titles carry the paper's figure number ("Figure 10") or, for the
studies the paper does not have, a plain name. Angles in rad, tracking errors in mrad, hand
positions in m, hand errors in mm.
"""
from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..fileio import atomic_write_bytes  # noqa: E402

DPI = 100
LINKS = ("link 1 (shoulder)", "link 2 (elbow)")


def save_png(fig, path, *, what: str = "output") -> None:
    """Write ``fig`` as PNG to ``path`` atomically and close it (``what`` names the output in
    a one-line :class:`~viscoarm.errors.OutputError`)."""
    atomic_write_bytes(path, png_bytes(fig), what=what)


def png_bytes(fig) -> bytes:
    """``fig`` as PNG bytes at :data:`DPI`; the figure is closed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.image import imsave
    # one draw (the layout engine runs within it), then the pixels encoded: the same bytes
    # as fig.savefig(buf, format="png", dpi=DPI, ...) (tested), which draws the figure twice
    # when it has a layout engine (once without rendering, for the layout, then again):
    # 20-30 % of each figure's cost
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    fig.set_dpi(DPI)
    canvas.draw()
    buf = io.BytesIO()
    imsave(buf, canvas.buffer_rgba(), format="png", origin="upper", dpi=DPI,
           metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _plain_log(ax) -> None:
    """Log y axis with plain numbers (3, 10, 30) instead of 3 x 10^0."""
    from matplotlib.ticker import LogFormatter
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(3, 1)))
    ax.yaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(3, 1)))


def _title(fig, number, text: str) -> None:
    fig.suptitle(f"Figure {number}: {text}" if number else text, fontsize=11)


# ---------------------------------------------------------------------------- stage 1
def fig6_viscoelasticity(human, scaled):
    """Paper Figure 6: joint stiffness R and viscosity D, human and scaled to the robot."""
    from ..human import plot_viscoelasticity
    fig = plot_viscoelasticity(human, scaled)
    fig.set_size_inches(9.5, 4.0)
    _title(fig, 6, "multi-joint arm stiffness R and viscosity D, human and scaled to the robot")
    fig.tight_layout()
    return fig


def fig7_ellipses(q_path, R, params):
    """Paper Figure 7: hand stiffness ellipses along the target hand path."""
    from ..human import plot_stiffness_ellipses
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 5.2))
    plot_stiffness_ellipses(q_path, R, params, ax=axes[0], n=7, show_arm=True)
    axes[0].set_title("the arm at the start and the end of the reach", fontsize=9)
    plot_stiffness_ellipses(q_path, R, params, ax=axes[1], n=7)
    _title(fig, 7, "multi-joint viscoelasticity: hand stiffness ellipses along the target path")
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------- stage 2
def fig8_training(ds, seed: int):
    """Paper Figure 8: training data logged under PD control."""
    from ..learning import plot_dataset
    axes = plot_dataset(ds)
    fig = axes[0, 0].figure
    _title(fig, 8, f"training data of link 1 and link 2 under PD control (noise seed {seed})")
    return fig


# ---------------------------------------------------------------------------- stages 3-5
def _responses(runs: dict, title_number, title: str, *, styles=None):
    """Angles (top) and tracking errors (bottom) of several runs, per link."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True, constrained_layout=True)
    first = next(iter(runs.values()))
    cmap = plt.get_cmap("viridis")
    for j in range(2):
        axes[0, j].plot(first.t, first.ref[:, j], "k--", lw=1.4, label="target")
        for i, (name, run) in enumerate(runs.items()):
            st = (styles or {}).get(name, {"color": cmap(i / max(len(runs) - 1, 1))})
            axes[0, j].plot(run.t, run.q[:, j], lw=1.1, label=name, **st)
            axes[1, j].plot(run.t, 1e3 * (run.ref[:, j] - run.q[:, j]), lw=1.0, label=name, **st)
        axes[0, j].set_title(LINKS[j])
        axes[0, j].set_ylabel(f"theta{j + 1} [rad]")
        axes[1, j].set_ylabel(f"error theta{j + 1},ref - theta{j + 1} [mrad]")
        axes[1, j].set_xlabel("time [s]")
        axes[1, j].axhline(0.0, color="0.6", lw=0.6)
        for a in axes[:, j]:
            a.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="best")
    _title(fig, title_number, title)
    return fig


def fig10_c_sweep(runs_by_C: dict):
    """Paper Figure 10: responses of link 1 and 2 for each C against the target."""
    runs = {f"C = {C:g}": r for C, r in sorted(runs_by_C.items(), key=lambda kv: -kv[0])}
    return _responses(runs, 10, "SVR feedforward for each C: angles and tracking errors")


def fig_table3(rows: list, paper_rows: dict, paper_read: dict, chosen_C):
    """Table 3 as a plot: RMSE vs C per link, ours (mean +- std over seeds) and the paper's."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.0), constrained_layout=True)
    C = np.array([r["C"] for r in rows])
    m = np.array([r["rmse"] for r in rows])
    s = np.array([r.get("rmse_std", [0.0, 0.0]) for r in rows])
    pc = np.array(sorted(paper_read))
    for j in range(2):
        ax = axes[j]
        ax.errorbar(C, 1e3 * m[:, j], yerr=1e3 * s[:, j], fmt="o-", capsize=3,
                    label="ours (mean +- std over noise seeds)")
        ax.plot(pc, [1e3 * paper_read[c][j] for c in pc], "s--", color="C3",
                label="paper Table 3 (typo read as 0.0206)" if j == 0 else "paper Table 3")
        if j == 0:
            top = 1e3 * max(np.max(m[:, 0] + s[:, 0]), 0.03) * 1.15
            ax.set_ylim(0, top)
            ax.annotate(f"C = 7 printed {paper_rows[7.0][0]:g} rad (off scale)",
                        xy=(7.0, top), xytext=(0.3, 0.93 * top), color="C3", fontsize=7,
                        arrowprops={"arrowstyle": "->", "color": "C3"})
        ax.axvline(chosen_C[j], color="C2", lw=0.8, ls=":", label=f"our choice C = {chosen_C[j]:g}")
        ax.set_xscale("log")
        ax.set_xlabel("SVR hyperparameter C [-]")
        ax.set_ylabel(f"RMSE {LINKS[j]} [mrad]")
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=7)
    _title(fig, None, "Table 3 as a plot: tracking RMSE against C (paper eq. 60)")
    return fig


FF_STYLE = {"none": {"color": "C7"}, "mechanical model": {"color": "C1"},
            "SVR": {"color": "C0"}}
FF_LABEL = {"none": "none", "mechanical": "mechanical model", "svr": "SVR"}


def fig11_13(runs: dict, which: tuple, number: int, title: str):
    """Paper Figures 11-13: feedforward comparisons (``which`` of none/mechanical/svr)."""
    sel = {FF_LABEL[k]: runs[k] for k in which}
    return _responses(sel, number, title, styles=FF_STYLE)


def fig14_hand(runs: dict):
    """Paper Figure 14: hand path, target and measured (proposed controller), and hand error."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), constrained_layout=True)
    ax = axes[0]
    svr = runs["svr"]
    ax.plot(svr.hand_ref[:, 0], svr.hand_ref[:, 1], "k--", lw=1.5, label="target")
    for k in ("none", "mechanical", "svr"):
        r = runs[k]
        ax.plot(r.hand[:, 0], r.hand[:, 1], lw=1.6 if k == "svr" else 0.9,
                alpha=1.0 if k == "svr" else 0.6, label=f"measured, FF {FF_LABEL[k]}",
                **FF_STYLE[FF_LABEL[k]])
    ax.plot(*svr.hand_ref[0], "ko", ms=4)
    ax.plot(*svr.hand_ref[-1], "k^", ms=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("hand x [m]")
    ax.set_ylabel("hand y [m]")
    ax.set_title("hand path (start o, end ^)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax = axes[1]
    for k in ("none", "mechanical", "svr"):
        r = runs[k]
        ax.plot(r.t, 1e3 * np.linalg.norm(r.hand - r.hand_ref, axis=1), lw=1.0,
                label=f"FF {FF_LABEL[k]}", **FF_STYLE[FF_LABEL[k]])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("hand position error |x - x_ref| [mm]")
    ax.set_title("hand error")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    _title(fig, 14, "multi-joint arm movement: hand path, target and measured")
    return fig


# ---------------------------------------------------------------------------- stage 6
def fig_k_sweep(rows: list, k_crit):
    """Operator design: RMSE against k per mismatch, and the Lipschitz estimate against k."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), constrained_layout=True)
    mismatches = list(dict.fromkeys(r["mismatch"] for r in rows))
    unbounded_shown = False
    for i, m in enumerate(mismatches):
        rs = [r for r in rows if r["mismatch"] == m]
        k = np.array([r["k"] for r in rs])
        for j in range(2):
            e = np.array([r["rmse"][j] if r["rmse"][j] is not None else np.nan for r in rs])
            ax = axes[j]
            ax.plot(k, 1e3 * e, "o-", color=f"C{i}", label=f"inertia x{m:g}")
            bad = np.array([not r["stable"] for r in rs])
            if bad.any():
                ax.plot(k[bad], 1e3 * e[bad], "x", color="k", ms=8,
                        label="unstable / saturated" if i == 0 else None)
        lk = [(r["k"], r.get("lipschitz")) for r in rs if r.get("lipschitz", "absent") != "absent"
              and r["k"] > 0]
        if lk:
            kk = np.array([a for a, _ in lk])
            vv = np.array([np.inf if b is None else b for _, b in lk], float)
            fin = np.isfinite(vv)
            axes[2].plot(kk[fin], vv[fin], "o-", color=f"C{i}", label=f"inertia x{m:g}")
            if (~fin).any():
                axes[2].plot(kk[~fin], np.full((~fin).sum(), 1e3), "^", color=f"C{i}",
                             label=None if unbounded_shown else "unbounded (drawn at 1e3)")
                unbounded_shown = True
    for j in range(2):
        _plain_log(axes[j])
        axes[j].set_xlabel("operator design parameter k [-]")
        axes[j].set_ylabel(f"RMSE {LINKS[j]} [mrad]")
        axes[j].grid(True, alpha=0.3, which="both")
    axes[2].axhline(1.0, color="k", lw=0.8, ls="--", label="robust-stability bound 1")
    if k_crit is not None:
        for a in axes:
            a.axvline(k_crit, color="C3", lw=0.9, ls=":", label=f"k_crit = {k_crit:.3f}")
    _plain_log(axes[2])
    axes[2].set_xlabel("operator design parameter k [-]")
    axes[2].set_ylabel("Lipschitz estimate ||[A(N+dN) - A N] M^-1|| [-]")
    axes[2].grid(True, alpha=0.3, which="both")
    for a in axes:
        a.legend(fontsize=7)
    _title(fig, None, "Operator design (paper section 4.3): tracking RMSE and robust-stability "
                      "estimate against k")
    return fig


def fig_ablation(rows: list):
    """With and without the operator loop, per feedforward and inertia mismatch."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    labels = [f"FF {r['feedforward']}\ninertia x{r['mismatch']:g}" for r in rows]
    x = np.arange(len(rows))
    w = 0.38
    for j in range(2):
        ax = axes[j]
        wo = [1e3 * r["rmse_without"][j] for r in rows]
        wi = [1e3 * r["rmse_with"][j] for r in rows]
        ax.bar(x - w / 2, wo, w, label="without operator loop", color="C7")
        ax.bar(x + w / 2, wi, w, label=f"with operator loop (k = {rows[0]['k']:g})", color="C0")
        ax.set_xticks(x, labels, fontsize=7)
        ax.set_ylabel(f"RMSE {LINKS[j]} [mrad]")
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    _title(fig, None, "Operator design ablation: with and without the coprime-factorisation loop")
    return fig


# ---------------------------------------------------------------------------- stage 7
def fig_generalisation(rows: list, test_trajectories: list):
    """RMSE of every learner (rows) on every test trajectory (columns), per link, in mrad."""
    learners = list(dict.fromkeys(r["learner"] for r in rows))
    trajs = list(test_trajectories) or list(dict.fromkeys(r["trajectory"] for r in rows))
    fig, axes = plt.subplots(1, 2, figsize=(13, 0.45 * len(learners) + 2.4),
                             constrained_layout=True)
    for j in range(2):
        M = np.full((len(learners), len(trajs)), np.nan)
        seen = np.zeros_like(M, dtype=bool)
        for r in rows:
            if r["trajectory"] in trajs:
                a, b = learners.index(r["learner"]), trajs.index(r["trajectory"])
                M[a, b] = np.nan if r["rmse"][j] is None else 1e3 * r["rmse"][j]
                seen[a, b] = bool(r.get("seen"))
        ax = axes[j]
        im = ax.imshow(M, cmap="viridis_r", aspect="auto")
        for a in range(M.shape[0]):
            for b in range(M.shape[1]):
                if np.isfinite(M[a, b]):
                    ax.text(b, a, f"{M[a, b]:.1f}" + ("*" if seen[a, b] else ""), ha="center",
                            va="center", fontsize=7,
                            color="w" if M[a, b] > np.nanmedian(M) else "k")
        ax.set_xticks(range(len(trajs)), trajs, rotation=25, ha="right", fontsize=8)
        ax.set_yticks(range(len(learners)), learners, fontsize=8)
        ax.set_title(f"RMSE {LINKS[j]} [mrad] (* = trained on this trajectory)", fontsize=9)
        fig.colorbar(im, ax=ax, label="RMSE [mrad]")
    _title(fig, None, "Beyond the paper: generalisation of the learned feedforward to unseen "
                      "trajectories")
    return fig


def fig_autotune(rows: list):
    """Test RMSE of each automatic hyperparameter choice, and its cost."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.0), constrained_layout=True)
    names = [r["method"] for r in rows]
    x = np.arange(len(rows))
    w = 0.38
    ax = axes[0]
    for j in range(2):
        ax.bar(x + (j - 0.5) * w, [1e3 * r["rmse_test"][j] for r in rows], w, label=LINKS[j])
    ax.set_xticks(x, names)
    ax.set_ylabel("test RMSE [mrad]")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    axes[1].bar(x, [r["cost_s"] for r in rows], 0.5, color="C2")
    axes[1].set_xticks(x, names)
    axes[1].set_ylabel("cost of the choice [s] (wall time)")
    axes[1].grid(True, axis="y", alpha=0.3)
    _title(fig, None, "Beyond the paper: automatic choice of C, epsilon and kernel width")
    return fig


def fig_refinement(rows: list, rows_no_operator: list | None = None, k: float | None = None):
    """RMSE per refinement iteration (0 = trained on PD data, as the paper); dashed, the same
    retraining without the operator loop."""
    fig, ax = plt.subplots(figsize=(6.5, 4.0), constrained_layout=True)
    it = [r["iteration"] for r in rows]
    with_op = "" if k is None else f", operator k = {k:g}"
    for j in range(2):
        line, = ax.plot(it, [1e3 * r["rmse"][j] for r in rows], "o-",
                        label=f"{LINKS[j]}{with_op}")
        if rows_no_operator:
            ax.plot([r["iteration"] for r in rows_no_operator],
                    [1e3 * r["rmse"][j] for r in rows_no_operator], "s--",
                    color=line.get_color(), alpha=0.7, label=f"{LINKS[j]}, no operator loop")
    ax.set_xticks(it)
    ax.set_xlabel("iteration [-] (0: trained on PD data)")
    ax.set_ylabel("RMSE [mrad]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    _title(fig, None, "Beyond the paper: iterative refinement of the SVR feedforward")
    return fig
