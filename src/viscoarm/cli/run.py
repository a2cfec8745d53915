"""``viscoarm run``: one closed-loop run of the control system, simulated or on a device."""
from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from ..errors import ParameterError
from ..loop.run import Run
from ..params import INTEGRATORS, MAX_MODES
from .common import check_out_file, echo_json, load_preset, load_trajectory
from .main import cli


def _feedforward(kind: str, model_path, params):
    if kind == "none" or kind == "mechanical":
        if model_path is not None:
            raise ParameterError(f"--model: expected only with --feedforward svr, got it with "
                                 f"--feedforward {kind}")
        return kind
    if model_path is None:
        raise ParameterError("--model: expected a model file from 'viscoarm train' with "
                             "--feedforward svr, got none")
    from ..learning.feedforward import SVRFeedforwardController
    from ..learning.modelfile import load_model
    model = load_model(model_path, max_volts=params.equipment.da_range)
    meta = getattr(model, "meta_", {}) or {}
    if meta.get("target") == "residual":
        from ..learning.residual import ResidualSVRFeedforward
        return ResidualSVRFeedforward(params, model)
    return SVRFeedforwardController(model)


def _cutoff(text, what: str, *, none_ok: bool, nyquist: float):
    """A filter cut-off option: a number in (0, Nyquist) [Hz] (or 'none' if allowed)."""
    if text is None:
        return None
    if none_ok and str(text).lower() in ("none", "off"):
        return "none"
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (0.0 < v < nyquist):
        extra = " or 'none'" if none_ok else ""
        raise ParameterError(f"{what}: expected a cut-off in (0, {nyquist:g}) Hz{extra}, got "
                             f"{text!r}")
    return v


def _k(text: str):
    if text.lower() in ("none", "off", "0"):
        return None
    try:
        k = float(text)
    except ValueError:
        k = float("nan")
    if not (0.0 <= k < 1.0):
        raise ParameterError(f"--k: expected a number in [0, 1) or 'none', got {text!r}")
    return k


def _animation_path(text):
    """``--animate``: a .gif (or .mp4 with ffmpeg) file path, checked before the run."""
    if text is None:
        return None
    from pathlib import Path
    p = check_out_file(text, "--animate")
    suffix = p.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ParameterError(f"--animate: expected a file name ending in .gif or .mp4, got "
                             f"{text!r}")
    if suffix == ".mp4":
        from matplotlib import animation
        if not animation.writers.is_available("ffmpeg"):
            raise ParameterError(f"--animate: expected .gif, or .mp4 with ffmpeg installed, got "
                                 f"{text!r} and no ffmpeg on the PATH")
    return Path(p)


def _log_path(log_path, out_path, say) -> Path:
    """The tick log of a real-time run: ``--log`` (refused if the file exists: a log is never
    replaced), else ``OUT.ticks.jsonl`` or ``run.ticks.jsonl``, numbered (``run-2.ticks.jsonl``,
    ...) when taken, which ``say`` tells (the JSON result holds the name too)."""
    from ..fileio import check_output_path, free_name
    if log_path is not None:
        p = check_output_path(log_path, "--log")
        if p.exists():
            raise ParameterError(f"--log: expected a new file name (a tick log is never "
                                 f"replaced), got the existing {str(log_path)!r}")
        return p
    default = Path(str(out_path.with_suffix("")) + ".ticks.jsonl" if out_path
                   else "run.ticks.jsonl")
    p = free_name(check_output_path(default, "tick log"))
    if p != default and say is not None:
        say(f"{default} exists; writing the tick log to {p}")
    return p


@cli.command("run")
@click.option("--feedforward", type=click.Choice(["none", "mechanical", "svr"]), default="none",
              show_default=True, help="Feedforward member (svr needs --model).")
@click.option("--model", type=click.Path(dir_okay=False), default=None,
              help="SVR model file from 'viscoarm train'.")
@click.option("--feedback", type=click.Choice(["viscoelastic", "pd", "lqr"]),
              default="viscoelastic", show_default=True,
              help="C(e) = D e_dot + R e (eq. 51), the diagonal PD baseline, or an LQR designed "
                   "on the linear model (viscoarm.analysis.lqr; needs python-control).")
@click.option("--trajectory", type=click.Path(dir_okay=False), default=None,
              help="Trajectory CSV (t, theta1, theta2 in s, rad); default: the default reach.")
@click.option("--preset", default="paper", show_default=True, help="Preset name or TOML file.")
@click.option("--k", "k_text", default=None,
              help="Operator design parameter k in [0, 1), or 'none' (default 0.3, assumed).")
@click.option("--structure", type=click.Choice(["coprime", "observer", "both"]), default=None,
              help="Operator structure (viscoarm.control.operators; default coprime): the "
                   "coprime loop of Figure 9b, the disturbance observer of eq. 54, or both. "
                   "Needs a numeric --k (observer ignores its value).")
@click.option("--fc-velocity", "fc_velocity_text", default=None,
              help="Cut-off of the velocity estimator's RC filter [Hz] (default 10, assumed).")
@click.option("--fc-diff", "fc_diff_text", default=None,
              help="Cut-off of the operator's differentiation filter F [Hz], or 'none' "
                   "(default 10, assumed).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Sensor-noise seed.")
@click.option("--modes", type=click.IntRange(0, MAX_MODES), default=None,
              help="Assumed modes of link 2 (default: the preset's).")
@click.option("--integrator", type=click.Choice(list(INTEGRATORS)), default=None,
              help="Simulated arm's integrator (default: the preset's equipment.integrator, "
                   "exp4 in the shipped ones): exp4, the exponential integrator, about 8x "
                   "faster than rk4 on the flexible arm at the reference's accuracy "
                   "(viscoarm.equipment.expint); rk4, the reference; or ros2, the fastest and "
                   "least accurate "
                   "(n_modes >= 1; its accuracy: viscoarm.loop.fused). The run goes through "
                   "viscoarm.simulate (the fused compiled loop).")
@click.option("--out", default=None, help="Write the run as OUT.csv + OUT.json.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
@click.option("--realtime", is_flag=True,
              help="Pace by the wall clock (needs --device; a free-running device is always "
                   "paced so).")
@click.option("--device", default=None, metavar="URL",
              help="udp://HOST:PORT: run on that device (the plant; --preset is the "
                   "controller's model): a free-running one paced by the wall clock, a "
                   "lockstep one in its simulated time, both supervised.")
@click.option("--key", "key_path", type=click.Path(dir_okay=False), default=None,
              help="Shared key file of a device that authenticates (with --device).")
@click.option("--rt-priority", type=click.IntRange(1, 99), default=None,
              help="With --device: run the pre-flight and the loop under SCHED_FIFO at this "
                   "priority (Linux, root or CAP_SYS_NICE).")
@click.option("--log", "log_path", default=None,
              help="Crash-safe tick log of a --device run, a new file (default OUT.ticks.jsonl "
                   "or run.ticks.jsonl, numbered run-2.ticks.jsonl, ... when taken).")
@click.option("--animate", "animate_path", default=None, metavar="FILE",
              help="Also write an animation of the arm (link 2's deflection scaled) and the "
                   "target: FILE.gif, or FILE.mp4 where ffmpeg is installed.")
def run_cmd(feedforward, model, feedback, trajectory, preset, k_text, structure,
            fc_velocity_text, fc_diff_text, seed, modes, integrator, out, as_json, realtime,
            device, key_path, rt_priority, log_path, animate_path):
    """Run the two-degree-of-freedom controller (paper Figure 5) once and report RMSE (eq. 60).

    Prints {"rmse": [link1, link2], ...} in rad with --json.
    """
    from ..control.operators import FC_DIFF
    from ..control.system import make_controller
    from ..control.system import DEFAULT_K
    from ..control.velocity import FC_VELOCITY

    params = load_preset(preset)
    nyquist = 0.5 / params.sample_time
    fc_velocity = _cutoff(fc_velocity_text, "--fc-velocity", none_ok=False, nyquist=nyquist)
    fc_diff = _cutoff(fc_diff_text, "--fc-diff", none_ok=True, nyquist=nyquist)
    out_path = check_out_file(out, derived=Run.paths)
    anim_path = _animation_path(animate_path)
    traj = load_trajectory(trajectory, params)
    k = DEFAULT_K if k_text is None else _k(k_text)
    if k is None and (structure is not None or fc_diff is not None):
        raise ParameterError(f"--{'structure' if structure is not None else 'fc-diff'}: "
                             f"expected an operator loop (a numeric --k), got --k {k_text}")
    ff = _feedforward(feedforward, model, params)
    if feedback == "lqr":
        from ..analysis.lqr import lqr_feedback
        feedback = lqr_feedback(params, traj.q[0])
    loop = {"structure": structure or "coprime",
            "fc_diff": FC_DIFF if fc_diff is None else (None if fc_diff == "none" else fc_diff),
            "fc_velocity": FC_VELOCITY if fc_velocity is None else fc_velocity}
    try:
        with np.errstate(over="raise", invalid="raise"):     # an overflow is an error, not noise
            ctrl = make_controller(params, traj, feedforward=ff, feedback=feedback, k=k,
                                   **loop)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        if isinstance(exc, ParameterError):
            raise
        # every option is validated by now: extreme (if individually valid) preset values remain
        raise ParameterError(f"--preset {params.name}: expected an arm the controller can be "
                             f"designed for, got a numerical failure ({exc.__class__.__name__}: "
                             f"{exc})") from None
    if realtime or device:
        if not device:
            raise ParameterError("--realtime: expected --device udp://HOST:PORT with it (the "
                                 "arm it paces), got no --device")
        for name, value in (("--integrator", integrator), ("--modes", modes)):
            if value is not None:
                raise ParameterError(f"{name}: expected none with --device (the device is the "
                                     f"plant), got {value!r}")
        from ..equipment.packets import load_key
        key = load_key(key_path) if key_path is not None else None
        from ..loop.realtime import run_on_device
        say = None if as_json else (lambda line: click.echo(f"viscoarm run: {line}"))
        lp = _log_path(log_path, out_path, say)
        run = run_on_device(device, ctrl, traj, log_path=lp, params=params, seed=seed,
                            report=say, key=key, rt_priority=rt_priority)
        integrator = None
    else:
        given = [n for n, v in (("--key", key_path), ("--log", log_path),
                                ("--rt-priority", rt_priority)) if v is not None]
        if given:
            raise ParameterError(f"{given[0]}: expected only with --device, got it without")
        from ..loop.engine import SimulationBlowUp, simulate
        integrator = integrator or params.equipment.integrator
        try:
            run = simulate(params, ctrl, traj, integrator=integrator, seed=seed, n_modes=modes,
                           label=ctrl.label)
        except SimulationBlowUp as exc:     # extreme but individually valid preset values
            raise ParameterError(f"--{exc}") from None
    if out_path is not None:
        run.save(out_path)
    if anim_path is not None:
        run.animate(anim_path, params=params)
    result = {"rmse": run.rmse().tolist(), "metrics": run.metrics(), "controller": ctrl.label,
              "feedforward": feedforward, "k": k, "preset": params.name, "seed": seed,
              "structure": loop["structure"] if k is not None else None,
              "fc_velocity": loop["fc_velocity"],
              "fc_diff": loop["fc_diff"] if k is not None else None,
              "integrator": integrator,
              "trajectory": getattr(traj, "name", "trajectory"), "faults": run.faults}
    if "preflight" in run.meta:
        result.update(preflight=run.meta["preflight"], log=run.meta.get("log"),
                      device={"url": device, "lockstep": run.meta.get("device_lockstep"),
                              "hold": run.meta.get("device_hold"),
                              "move": run.meta.get("move")})
    if as_json:
        echo_json(result)
    else:
        r = result["rmse"]
        click.echo(f"{ctrl.label}: RMSE link 1 = {r[0]:.5f} rad, link 2 = {r[1]:.5f} rad")
        if out_path is not None:
            click.echo(f"wrote {out_path.with_suffix('.csv')} and {out_path.with_suffix('.json')}")
        if anim_path is not None:
            click.echo(f"wrote {anim_path}")
    if run.faults:      # the run, its log and its outputs are kept; the exit code says why
        from ..loop.realtime import raise_if_faulted
        raise_if_faulted(run)
    return 0
