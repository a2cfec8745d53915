"""``viscoarm run``: one closed-loop run of the control system, simulated or on a device."""
from __future__ import annotations

import click
import numpy as np

from ..errors import ParameterError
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
    model = load_model(model_path)
    meta = getattr(model, "meta_", {}) or {}
    if meta.get("target") == "residual":
        from ..learning.residual import ResidualSVRFeedforward
        return ResidualSVRFeedforward(params, model)
    return SVRFeedforwardController(model)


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


@cli.command("run")
@click.option("--feedforward", type=click.Choice(["none", "mechanical", "svr"]), default="none",
              show_default=True, help="Feedforward member (svr needs --model).")
@click.option("--model", type=click.Path(dir_okay=False), default=None,
              help="SVR model file from 'viscoarm train'.")
@click.option("--feedback", type=click.Choice(["viscoelastic", "pd"]), default="viscoelastic",
              show_default=True, help="C(e) = D e_dot + R e (eq. 51) or the diagonal PD baseline.")
@click.option("--trajectory", type=click.Path(dir_okay=False), default=None,
              help="Trajectory CSV (t, theta1, theta2 in s, rad); default: the default reach.")
@click.option("--preset", default="paper", show_default=True, help="Preset name or TOML file.")
@click.option("--k", "k_text", default=None,
              help="Operator design parameter k in [0, 1), or 'none' (default 0.3, assumed).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Sensor-noise seed.")
@click.option("--modes", type=click.IntRange(0, MAX_MODES), default=None,
              help="Assumed modes of link 2 (default: the preset's).")
@click.option("--integrator", type=click.Choice(list(INTEGRATORS)), default=None,
              help="Simulated arm's integrator (default: the preset's equipment.integrator, "
                   "rk4 in the shipped ones): rk4, the reference; exp4, the exponential "
                   "integrator, about 8x faster on the flexible arm at the reference's accuracy "
                   "(viscoarm.equipment.expint); or ros2, the fastest and least accurate "
                   "(n_modes >= 1; its accuracy: viscoarm.loop.fused). The run goes through "
                   "viscoarm.simulate (the fused compiled loop).")
@click.option("--out", default=None, help="Write the run as OUT.csv + OUT.json.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
@click.option("--realtime", is_flag=True, help="Pace by wall clock and drive --device.")
@click.option("--device", default=None, help="udp://127.0.0.1:PORT (with --realtime).")
@click.option("--log", "log_path", default=None,
              help="Crash-safe tick log for --realtime (default OUT.ticks.jsonl or run.ticks.jsonl).")
def run_cmd(feedforward, model, feedback, trajectory, preset, k_text, seed, modes, integrator,
            out, as_json, realtime, device, log_path):
    """Run the two-degree-of-freedom controller (paper Figure 5) once and report RMSE (eq. 60).

    Prints {"rmse": [link1, link2], ...} in rad with --json.
    """
    from ..control.system import make_controller
    from ..control.system import DEFAULT_K

    params = load_preset(preset)
    out_path = check_out_file(out)
    traj = load_trajectory(trajectory, params)
    k = DEFAULT_K if k_text is None else _k(k_text)
    ff = _feedforward(feedforward, model, params)
    try:
        with np.errstate(over="raise", invalid="raise"):     # an overflow is an error, not noise
            ctrl = make_controller(params, traj, feedforward=ff, feedback=feedback, k=k)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        if isinstance(exc, ParameterError):
            raise
        # every option is validated by now: extreme (if individually valid) preset values remain
        raise ParameterError(f"--preset {params.name}: expected an arm the controller can be "
                             f"designed for, got a numerical failure ({exc.__class__.__name__}: "
                             f"{exc})") from None
    if realtime or device:
        if not (realtime and device):
            raise ParameterError("--device: expected --realtime --device udp://HOST:PORT together, "
                                 f"got realtime={realtime} device={device!r}")
        if integrator is not None:
            raise ParameterError("--integrator: expected none with --realtime (the device "
                                 f"integrates itself), got {integrator!r}")
        from ..loop.realtime import run_on_device
        lp = log_path or (str(out_path.with_suffix("")) + ".ticks.jsonl" if out_path
                          else "run.ticks.jsonl")
        run = run_on_device(device, ctrl, traj, log_path=lp, params=params, seed=seed)
    else:
        from ..loop.engine import SimulationBlowUp, simulate
        integrator = integrator or params.equipment.integrator
        try:
            run = simulate(params, ctrl, traj, integrator=integrator, seed=seed, n_modes=modes,
                           label=ctrl.label)
        except SimulationBlowUp as exc:     # extreme but individually valid preset values
            raise ParameterError(f"--{exc}") from None
    if out_path is not None:
        run.save(out_path)
    result = {"rmse": run.rmse().tolist(), "metrics": run.metrics(), "controller": ctrl.label,
              "feedforward": feedforward, "k": k, "preset": params.name, "seed": seed,
              "integrator": integrator,
              "trajectory": getattr(traj, "name", "trajectory"), "faults": run.faults}
    if as_json:
        echo_json(result)
    else:
        r = result["rmse"]
        click.echo(f"{ctrl.label}: RMSE link 1 = {r[0]:.5f} rad, link 2 = {r[1]:.5f} rad")
        if out_path is not None:
            click.echo(f"wrote {out_path.with_suffix('.csv')} and {out_path.with_suffix('.json')}")
    if run.faults:      # the run, its log and its outputs are kept; the exit code says why
        from ..loop.realtime import raise_if_faulted
        raise_if_faulted(run)
    return 0
