"""``viscoarm analyze``: linear analysis of the paper's loops with python-control."""
from __future__ import annotations

import math

import click

from ..errors import ParameterError
from ..params import MAX_MODES
from .common import echo_json, load_preset
from .main import cli

FEEDBACKS = ("viscoelastic", "pd", "lqr")


def parse_posture(text: str | None):
    """``--posture th1,th2`` [rad] -> (th1, th2); None -> None (the default reach's start)."""
    if text is None:
        return None
    try:
        vals = [float(s) for s in str(text).split(",")]
    except ValueError:
        vals = []
    if len(vals) != 2 or not all(math.isfinite(v) for v in vals):
        raise ParameterError(f"--posture: expected two joint angles 'theta1,theta2' [rad], "
                             f"got {text!r}")
    return tuple(vals)


def parse_k(text: str | None):
    """``--k``: a number in [0, 1) or 'none' (the feedback loop alone); None -> 0.3."""
    from ..control.system import DEFAULT_K
    if text is None:
        return DEFAULT_K
    if text.lower() in ("none", "off"):
        return None
    try:
        k = float(text)
    except ValueError:
        k = float("nan")
    if not (0.0 <= k < 1.0):
        raise ParameterError(f"--k: expected a number in [0, 1) or 'none', got {text!r}")
    return k


def feedback_object(name: str, params, posture=None):
    """The feedback named ``name`` (viscoelastic, pd, lqr) with the study's default gains; the
    LQR is designed at ``posture`` [rad] (default the reach's start)."""
    import numpy as np

    from ..control.feedback import PDFeedback, ViscoelasticFeedback
    from ..control.system import default_feedback_gains
    if name == "lqr":
        from ..analysis.lqr import lqr_feedback
        return lqr_feedback(params, posture)
    R, D = default_feedback_gains(params)
    if name == "pd":
        return PDFeedback(np.diag(R), np.diag(D))
    if name == "viscoelastic":
        return ViscoelasticFeedback(R, D)
    raise ParameterError(f"--feedback: expected one of {', '.join(FEEDBACKS)}, got {name!r}")


def check_out_dir(text: str):
    """``--out DIR``: a folder that exists or can be created (no file in the way)."""
    from pathlib import Path
    p = Path(text)
    try:
        for q in (p, *p.parents):
            if q.exists() and not q.is_dir():
                raise ParameterError(f"--out: expected a folder path, got {text!r} "
                                     f"({str(q)!r} is a file)")
    except OSError as exc:     # e.g. a name too long for the file system
        raise ParameterError(f"--out: expected a usable folder path, got {text[:200]!r} "
                             f"({exc.strerror or exc.__class__.__name__})") from None
    return p


def format_analysis(res: dict) -> str:
    """The analysis as plain text (margins per joint, modes, critical k)."""
    q = res["posture_rad"]
    L = [f"linear analysis about theta = ({q[0]:.4f}, {q[1]:.4f}) rad, {res['n_modes']} "
         f"mode(s) of link 2, dt = {res['dt']:g} s, feedback {res['feedback']}"]
    for name, lp in res["loops"].items():
        what = ("feedback alone" if name == "feedback" else
                f"feedback inside the operator loop, k = {res['k']:g}")
        L.append(f"{name} loop ({what}): {'stable' if lp['stable'] else 'UNSTABLE'}, "
                 f"largest closed-loop pole |z| = {lp['pole_radius']:.4f}, unstable when R and "
                 f"D are scaled by {lp['gain_limit']:.3g}")
        for j, m in enumerate(lp["joints"]):
            fgm = m["phase_crossover_hz"]
            fpm = m["gain_crossover_hz"]
            L.append(f"  joint {j + 1}: gain margin {m['gain_margin']:.3g} "
                     f"({m['gain_margin_db']:.1f} dB"
                     + (f" at {fgm:.2f} Hz" if fgm is not None else "") + "), phase margin "
                     f"{m['phase_margin_deg']:.1f} deg"
                     + (f" at {fpm:.2f} Hz" if fpm is not None else "")
                     + f", closed-loop bandwidth {m['bandwidth_hz']:.2f} Hz")
    for m in res["flexible_modes"]:
        line = (f"flexible mode {m['mode']}: open loop {m['open_loop_hz']:.1f} Hz, damping "
                f"{m['open_loop_damping']:.4f}")
        for name in res["loops"]:
            line += (f"; {name} loop {m[f'{name}_hz']:.1f} Hz, damping "
                     f"{m[f'{name}_damping']:.4f}")
        if m["decays_within_tick"]:
            line += " (decays within a tick: beyond the sampled loop's reach)"
        L.append(line)
    c = res["critical_k"]
    L.append(f"critical k: {c['python_control']:.4f} (python-control gain margin of the "
             f"operator loop on the nominal plant), {c['bezout']:.4f} (Bezout root radius), "
             f"{c['proposed_loop_on_arm']:.4f} (proposed loop on the linear arm)")
    return "\n".join(L)


@cli.command("analyze")
@click.option("--preset", default="paper", show_default=True, help="Preset name or TOML file.")
@click.option("--k", "k_text", default=None,
              help="Operator design parameter k in [0, 1), or 'none' (default 0.3, assumed).")
@click.option("--posture", default=None, metavar="TH1,TH2",
              help="Posture of the linearisation [rad] (default: the reach's start, 0.5236,1.5708).")
@click.option("--feedback", type=click.Choice(list(FEEDBACKS)), default="viscoelastic",
              show_default=True, help="Feedback of the loop (lqr: designed on the linear model).")
@click.option("--modes", type=click.IntRange(0, MAX_MODES), default=None,
              help="Retained modes of link 2 (default: the preset's).")
@click.option("--json", "as_json", is_flag=True, help="Print the analysis as JSON.")
@click.option("--out", "out_dir", default=None, metavar="DIR",
              help="Write analysis.json, bode.png and nyquist.png into DIR.")
def analyze_cmd(preset, k_text, posture, feedback, modes, as_json, out_dir):
    """Margins, bandwidth, flexible-mode damping and critical k of the paper's loops."""
    k = parse_k(k_text)
    q = parse_posture(posture)
    out = None if out_dir is None else check_out_dir(out_dir)
    params = load_preset(preset)
    from ..analysis import summary
    from ..analysis.linear import check_posture
    if q is not None:                 # within the preset's joint limits, before any work
        q = tuple(check_posture(q, params).tolist())
    fb = feedback_object(feedback, params, q)
    res = summary.analyze(params, posture=q, k=k, feedback=fb, n_modes=modes,
                          loops=out is not None)
    built = res.pop("_loops", None)
    if out is not None:
        from ..analysis.plots import bode_figure, nyquist_figure
        from ..fileio import atomic_write_json, finite
        from ..report.figures import save_png
        # the atomic writers make the folder; an OS error is a one-line OutputError (exit 2)
        save_png(bode_figure(built), out / "bode.png", what="--out")
        save_png(nyquist_figure(built), out / "nyquist.png", what="--out")
        atomic_write_json(out / "analysis.json", finite(res), what="--out")
    if as_json:
        echo_json(res)
    else:
        click.echo(format_analysis(res))
        if out is not None:
            click.echo(f"wrote {out / 'analysis.json'}, {out / 'bode.png'}, {out / 'nyquist.png'}")
    return 0
