"""Bode and Nyquist figures of the loops (python-control's ``bode_plot``, ``nyquist_plot``)."""
from __future__ import annotations

import numpy as np

from .linear import _control
from .summary import frequency_grid


def bode_figure(loops: dict, *, title: str = "Loop transfer, joint by joint"):
    """Bode diagram of each joint's loop-at-a-time transfer ``L_j`` of each loop in ``loops``
    (name -> :class:`~viscoarm.analysis.loops.Loop`), up to the Nyquist frequency; frequency in
    Hz, magnitude in dB, phase in deg. Returns the matplotlib figure."""
    import matplotlib.pyplot as plt
    ct = _control()
    systems, labels = [], []
    for name, loop in loops.items():
        for j, L in enumerate(loop.loop_at_a_time):
            systems.append(L)
            labels.append(f"{name}, joint {j + 1}")
    w = frequency_grid(next(iter(loops.values())).dt)
    fig = plt.figure(figsize=(8, 6), constrained_layout=True)
    cplt = ct.bode_plot(ct.frequency_response(systems, w), Hz=True, dB=True, label=labels,
                        title=title, display_margins=False)
    for ax in np.ravel(cplt.axes):
        ax.axhline(0.0 if ax is np.ravel(cplt.axes)[0] else -180.0, color="0.6", lw=0.8, ls=":")
    return cplt.figure if cplt.figure is not None else fig


def nyquist_figure(loops: dict, *, title: str = "Nyquist curves, joint by joint"):
    """Nyquist curves of each joint's loop-at-a-time transfer (positive frequencies up to the
    Nyquist frequency and their mirror), around -1; returns the matplotlib figure."""
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 6), constrained_layout=True)
    for name, loop in loops.items():
        for j, L in enumerate(loop.loop_at_a_time):
            w = frequency_grid(loop.dt)
            h = np.squeeze(L(np.exp(1j * w * loop.dt)))
            line, = ax.plot(h.real, h.imag, lw=1.2, label=f"{name}, joint {j + 1}")
            ax.plot(h.real, -h.imag, lw=0.8, ls="--", color=line.get_color())
    th = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(th), np.sin(th), color="0.7", lw=0.8)
    ax.plot([-1], [0], "r+", ms=12, mew=2)
    ax.set_xlim(-3.0, 1.0)
    ax.set_ylim(-2.0, 2.0)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=8)
    return fig
