"""Animations of runs: the arm moving, link 2 bent by its modal deflection (scaled, the scale
shown), the target and the hand's trace (:func:`animate_runs`, :meth:`Run.animate`).

Link 2's shape in its own frame is ``w(x) = sum_j phi_j(x) delta_j`` (assumed modes of
:mod:`viscoarm.dynamics.modes`, ``phi_j(L2) = 1``, so ``delta_j`` are the modal tip deflections
recorded in ``Run.modes``), drawn at ``scale`` times its size: at EI = 359 N m^2 the tip moves
micrometres, at 0.359 N m^2 millimetres. The joint angles drawn are the true ones
(``Run.q_true``) where the run has them, else the encoder angles.
"""
from __future__ import annotations

import dataclasses
import io
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from ..dynamics.modes import modal_data
from ..errors import ParameterError, expect
from ..fileio import atomic_write_bytes, check_output_path
from ..params import ArmParams

#: Largest drawn tip deflection as a fraction of L2 when the scale is chosen automatically
#: (assumed: a tenth of the link is visible and still reads as a bend, not a fold).
DRAWN_DEFLECTION = 0.1


def _arm(run, params) -> ArmParams:
    if params is not None:
        return params.arm if hasattr(params, "arm") else params
    arm = (run.meta.get("params") or {}).get("arm")
    if not isinstance(arm, dict):
        return ArmParams()
    names = {f.name for f in dataclasses.fields(ArmParams)}
    return ArmParams(**{k: tuple(v) if isinstance(v, list) else v for k, v in arm.items()
                        if k in names})


def _nice(x: float) -> float:
    """``x`` rounded down to 1, 2 or 5 times a power of ten."""
    if not (x > 0 and math.isfinite(x)):
        return 1.0
    e = math.floor(math.log10(x))
    m = x / 10**e
    return (5 if m >= 5 else 2 if m >= 2 else 1) * 10.0**e


def _geometry(run, arm: ArmParams, n_pts: int = 24):
    """Per tick: elbow (n, 2) and link-2 points (n, n_pts, 2) before scaling the deflection,
    the unit normal of link 2 (n, 2) and the deflection w (n, n_pts) [m]."""
    q = np.where(np.isfinite(run.q_true), run.q_true, run.q)
    t1, t12 = q[:, 0], q[:, 0] + q[:, 1]
    elbow = np.stack([arm.L1 * np.cos(t1), arm.L1 * np.sin(t1)], -1)
    u = np.stack([np.cos(t12), np.sin(t12)], -1)
    nrm = np.stack([-np.sin(t12), np.cos(t12)], -1)
    x = np.linspace(0.0, arm.L2, n_pts)
    axis = elbow[:, None, :] + x[None, :, None] * u[:, None, :]
    w = np.zeros((len(q), n_pts))
    if run.modes is not None and run.modes.shape[1]:
        md = modal_data(arm, run.modes.shape[1])
        w = np.nan_to_num(run.modes) @ md.shape(x).T
    return elbow, axis, nrm, w


def animate_runs(runs: dict, path, *, params=None, fps: float = 10.0, scale: float | None = None,
                 dpi: int = 80, max_frames: int | None = None, title: str | None = None) -> Path:
    """Animate one or more runs on one picture and write it to ``path``.

    Parameters
    ----------
    runs : dict of str -> Run
        Label -> run; all on the same time grid (the same reference), drawn in turn colours.
    path : str or Path
        ``.gif`` (Pillow, always available) or ``.mp4`` (needs ffmpeg on the PATH); written
        atomically (:func:`viscoarm.fileio.atomic_write_bytes`: a folder, device node, FIFO or
        socket there is refused, OS errors are one-line :class:`~viscoarm.errors.OutputError`).
    params : Params or ArmParams, optional
        The arm's geometry and mode shapes (default: each run's ``meta["params"]``).
    fps : float
        Frames per second of the animation and of the simulated time (real time), > 0.
    scale : float, optional
        Factor on link 2's deflection (default: the largest tip deflection of the runs drawn
        at :data:`DRAWN_DEFLECTION` L2, rounded down to 1, 2 or 5 x 10^k). Shown in the title.
    dpi : int
        Resolution of the frames (a 4.5 x 4.5 in figure).
    max_frames : int, optional
        At most this many frames (the run is sampled more sparsely).
    title : str, optional
        First line of the title.

    Returns
    -------
    Path
    """
    path = Path(path)
    suffix = path.suffix.lower()
    expect(suffix in (".gif", ".mp4"), "animation path", "a file name ending in .gif or .mp4",
           str(path), ParameterError)
    _check_options(runs, fps, scale)
    path = check_output_path(path, "animation path")     # refused before the work, not after
    _check_writer(suffix, repr(str(path)))
    data = animation_bytes(runs, suffix[1:], params=params, fps=fps, scale=scale, dpi=dpi,
                           max_frames=max_frames, title=title)
    return atomic_write_bytes(path, data, what="animation path")


def _check_options(runs, fps, scale) -> None:
    expect(isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0, "fps",
           "a positive frame rate [1/s]", fps, ParameterError)
    expect(scale is None or (isinstance(scale, (int, float)) and math.isfinite(scale)
                             and scale > 0), "scale", "a positive factor", scale, ParameterError)
    expect(isinstance(runs, dict) and len(runs) > 0, "runs", "a dict label -> Run",
           type(runs).__name__, ParameterError)


def _check_writer(suffix: str, got: str) -> None:
    from matplotlib import animation
    if suffix == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise ParameterError(f"animation path: expected .gif, or .mp4 with ffmpeg installed, "
                             f"got {got} and no ffmpeg on the PATH")


def animation_bytes(runs: dict, fmt: str = "gif", *, params=None, fps: float = 10.0,
                    scale: float | None = None, dpi: int = 80, max_frames: int | None = None,
                    title: str | None = None) -> bytes:
    """The animation of :func:`animate_runs` as the bytes of a ``fmt`` file ("gif" or "mp4"),
    written nowhere (the same bytes :func:`animate_runs` writes; the study's drawing process
    makes its animation with it)."""
    import matplotlib.pyplot as plt
    from matplotlib import animation

    expect(fmt in ("gif", "mp4"), "animation format", "gif or mp4", fmt, ParameterError)
    suffix = "." + fmt
    _check_options(runs, fps, scale)
    _check_writer(suffix, f"format {fmt!r}")
    items = list(runs.items())
    first = items[0][1]
    t = np.asarray(first.t, float)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.01
    stride = max(1, int(round(1.0 / (fps * dt))))
    frames = np.arange(0, len(t), stride)
    if max_frames is not None and len(frames) > max_frames:
        frames = np.linspace(0, len(t) - 1, int(max_frames)).round().astype(int)
    geo = []
    for label, run in items:
        arm = _arm(run, params)
        geo.append((label, run, arm) + _geometry(run, arm))
    tip = max((float(np.nanmax(np.abs(g[-1][:, -1]))) if g[-1].size else 0.0) for g in geo)
    if scale is None:
        scale = _nice(DRAWN_DEFLECTION * geo[0][2].L2 / tip) if tip > 0 else 1.0
    has_modes = any(r.modes is not None and r.modes.shape[1] for _, r in items)

    fig, ax = plt.subplots(figsize=(4.5, 4.5), dpi=dpi)
    fig.subplots_adjust(left=0.16, right=0.97, bottom=0.11, top=0.89)
    ref = first.hand_ref
    ax.plot(ref[:, 0], ref[:, 1], color="0.6", lw=1.0, ls="--", label="target path")
    target, = ax.plot([], [], "x", color="crimson", ms=9, mew=2, label="target")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    artists = []
    pts_all = [np.zeros((1, 2))]
    for i, (label, run, arm, elbow, axis, nrm, w) in enumerate(geo):
        c = colours[i % len(colours)]
        link1, = ax.plot([], [], "-", color=c, lw=4, solid_capstyle="round", alpha=0.8)
        link2, = ax.plot([], [], "-", color=c, lw=2.5, label=label)
        joints, = ax.plot([], [], "o", color="k", ms=4)
        trace, = ax.plot([], [], "-", color=c, lw=0.8, alpha=0.7)
        artists.append((link1, link2, joints, trace, run, elbow, axis, nrm, w))
        pts_all += [elbow, axis[:, -1], ref]
    allp = np.concatenate([p[np.all(np.isfinite(p), axis=1)] for p in pts_all])
    lo, hi = allp.min(0), allp.max(0)
    span = float(max(hi - lo)) * 0.55 + 0.02
    mid = 0.5 * (lo + hi)
    ax.set_xlim(mid[0] - span, mid[0] + span)
    ax.set_ylim(mid[1] - span, mid[1] + span)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="lower left", fontsize=7)
    defl = (f"link 2 deflection x{scale:g}" if has_modes else "rigid link 2 (no modes recorded)")
    head = title or "viscoarm"
    txt = ax.set_title("", fontsize=9)

    def draw(k):
        for link1, link2, joints, trace, run, elbow, axis, nrm, w in artists:
            e = elbow[k]
            shape = axis[k] + scale * w[k][:, None] * nrm[k][None, :]
            link1.set_data([0.0, e[0]], [0.0, e[1]])
            link2.set_data(shape[:, 0], shape[:, 1])
            joints.set_data([0.0, e[0]], [0.0, e[1]])
            trace.set_data(run.hand[:k + 1, 0], run.hand[:k + 1, 1])
        target.set_data([ref[k, 0]], [ref[k, 1]])
        txt.set_text(f"{head}: t = {t[k]:.2f} s\n{defl}")
        return []

    try:                      # rendered in memory (or a private temporary folder), then
        if suffix == ".gif":  # written by the one atomic writer
            buf = io.BytesIO()
            _save_gif(fig, draw, frames, fps, buf, [a[:4] for a in artists] + [(target, txt)])
            data = buf.getvalue()
        else:
            anim = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
            with tempfile.TemporaryDirectory(prefix="viscoarm-animation-") as tmp:
                movie = os.path.join(tmp, "animation.mp4")
                anim.save(movie, writer=animation.FFMpegWriter(fps=fps), dpi=dpi)
                with open(movie, "rb") as fh:
                    data = fh.read()
    finally:
        plt.close(fig)
    return data


def _save_gif(fig, draw, frames, fps, path, groups) -> None:
    """Frames by blitting (the axes, ticks and legend drawn once, then only the moving
    artists), written by Pillow as an animated GIF."""
    from PIL import Image
    moving = [a for g in groups for a in g]
    for a in moving:
        a.set_animated(True)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for k in frames:
        canvas.restore_region(background)
        draw(int(k))
        for a in moving:
            fig.draw_artist(a)
        buf = np.asarray(canvas.buffer_rgba())
        images.append(Image.fromarray(buf[..., :3].copy()).quantize(
            colors=64, method=Image.Quantize.FASTOCTREE))
    ms = int(round(1000.0 / fps))
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=ms,
                   loop=0, optimize=False)
