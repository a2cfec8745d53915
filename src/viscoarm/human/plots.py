"""Figures of the viscoelasticity: paper Figure 6 (the R and D entries) and Figure 7 (hand
stiffness ellipses along the hand path)."""
from __future__ import annotations

import numpy as np

from ..dynamics import forward_kinematics
from ..errors import ParameterError
from .handspace import ellipse, hand_stiffness

_ENTRIES = ("11", "12", "21", "22")   # paper eq. 52 naming (1 = shoulder, 2 = elbow)


def plot_stiffness_ellipses(q_path, R, params, ax=None, n: int = 7, scale: float | None = None,
                            show_arm: bool = False):
    """Hand stiffness ellipses at postures along the hand path (paper Figure 7).

    Parameters
    ----------
    q_path : array_like, shape (n_steps, 2)
        Joint angles along the path [rad] (e.g. ``Trajectory.q``).
    R : array_like, shape (2, 2)
        Joint stiffness [N m/rad] (the controller's, for the paper's figure).
    params : Params, ArmParams or ArmSegments
        Link lengths of the arm that moves along ``q_path``.
    ax : matplotlib Axes, optional
        Axes to draw on; a new figure if None.
    n : int
        Number of ellipses (>= 1), at postures evenly spaced in arc length along the hand path
        (the samples nearest to those points; the first and the last sample are included).
    scale : float, optional
        Drawing scale [m per N/m]: an ellipse's semi-axis is ``scale * eigenvalue`` of K_hand.
        Default: the largest semi-axis is 45 % of the path length between two ellipses,
        kept within 2-10 % of the arm's reach.
    show_arm : bool
        Draw the links at the first and last posture.

    Returns
    -------
    matplotlib Axes
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse

    q_path = np.atleast_2d(np.asarray(q_path, dtype=float))
    if q_path.ndim != 2 or q_path.shape[1] != 2 or len(q_path) == 0:
        raise ParameterError(f"q_path: expected shape (n_steps, 2) [rad], got {q_path.shape}")
    if int(n) < 1:
        raise ParameterError(f"n: expected an integer >= 1, got {n!r}")
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 5.0))
    hand = forward_kinematics(q_path, params)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(hand, axis=0), axis=1))])
    if arc[-1] > 0:
        idx = np.unique(np.searchsorted(arc, np.linspace(0, arc[-1], int(n))).clip(0, len(arc) - 1))
    else:
        idx = np.array([0])
    K = hand_stiffness(q_path[idx], R, params)
    major, minor, angle = ellipse(K)
    major, minor, angle = np.atleast_1d(major), np.atleast_1d(minor), np.atleast_1d(angle)
    reach = params_reach(params)
    if scale is None:
        semi = 0.45 * arc[-1] / max(len(idx) - 1, 1)
        scale = float(np.clip(semi, 0.02 * reach, 0.10 * reach)) / float(np.max(major))
    ax.plot(hand[:, 0], hand[:, 1], "k-", lw=1.0, label="hand path")
    for k, i in enumerate(idx):
        e = Ellipse(xy=hand[i], width=2 * scale * major[k], height=2 * scale * minor[k],
                    angle=np.degrees(angle[k]), fill=False, color="C0", lw=1.2,
                    label="stiffness ellipse" if k == 0 else None)
        ax.add_patch(e)
        ax.plot(*hand[i], "o", color="C0", ms=2.5)
    if show_arm:
        a = params_lengths(params)
        for i, style in ((0, "-"), (len(q_path) - 1, "--")):
            t1 = q_path[i, 0]
            elbow = (a[0] * np.cos(t1), a[0] * np.sin(t1))
            ax.plot([0, elbow[0], hand[i, 0]], [0, elbow[1], hand[i, 1]], style, color="0.6",
                    lw=2, label="arm (start)" if i == 0 else "arm (end)")
        ax.plot(0, 0, "ks", ms=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"Hand stiffness K = J^-T R J^-1\n(semi-axis {scale * 1e3:.3g} mm per N/m; "
                 f"max {float(np.max(major)):.3g} N/m)", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    ax.autoscale_view()
    return ax


def params_lengths(params) -> tuple[float, float]:
    """(L1, L2) [m] of a Params, ArmParams or ArmSegments."""
    a = getattr(params, "arm", params)
    return float(a.L1), float(a.L2)


def params_reach(params) -> float:
    """L1 + L2 [m]."""
    l1, l2 = params_lengths(params)
    return l1 + l2


def _matrices(x):
    if hasattr(x, "R") and hasattr(x, "D"):
        return np.asarray(x.R, dtype=float), np.asarray(x.D, dtype=float)
    R, D = x
    return np.asarray(R, dtype=float), np.asarray(D, dtype=float)


def plot_viscoelasticity(human, scaled, ax=None, log: bool = True):
    """The four entries of R and D, human and scaled to the robot (paper Figure 6).

    Parameters
    ----------
    human : Viscoelasticity or (R, D)
        Human values, R [N m/rad], D [N m s/rad].
    scaled : ScaledViscoelasticity, Viscoelasticity or (R, D)
        Values used on the robot.
    ax : sequence of two matplotlib Axes, optional
        (stiffness axes, viscosity axes); a new figure with two axes if None.
    log : bool
        Logarithmic value axis (the human and robot values differ by 30-100x).

    Returns
    -------
    matplotlib Figure
    """
    import matplotlib.pyplot as plt

    Rh, Dh = _matrices(human)
    Rr, Dr = _matrices(scaled)
    if ax is None:
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    else:
        axes = list(ax)
        if len(axes) != 2:
            raise ParameterError(f"ax: expected two axes (R, D), got {len(axes)}")
        fig = axes[0].figure
    x = np.arange(4)
    w = 0.38
    hname = getattr(human, "name", "human")
    for a, (sym, unit, H, S) in zip(axes, (("R", "N m/rad", Rh, Rr), ("D", "N m s/rad", Dh, Dr))):
        hv, sv = H.reshape(-1), S.reshape(-1)
        b1 = a.bar(x - w / 2, hv, w, label=f"human ({hname})", color="C1")
        b2 = a.bar(x + w / 2, sv, w, label="robot (scaled)", color="C0")
        for bars, vals in ((b1, hv), (b2, sv)):
            for bar, v in zip(bars, vals):
                a.annotate(f"{v:.3g}", (bar.get_x() + bar.get_width() / 2, v), ha="center",
                           va="bottom", fontsize=7)
        a.set_xticks(x, [f"{sym}{e}" for e in _ENTRIES])
        a.set_ylabel(f"{sym} [{unit}]")
        if log:
            a.set_yscale("log")
        a.set_title("Stiffness" if sym == "R" else "Viscosity", fontsize=10)
        a.legend(fontsize=7)
    fig.tight_layout()
    return fig
