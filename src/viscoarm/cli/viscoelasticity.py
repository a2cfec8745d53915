"""``viscoarm viscoelasticity``: human arm joint viscoelasticity (list, show, scale, estimate,
simulate-perturbation). See :mod:`viscoarm.human`."""
from __future__ import annotations

import json

import click
import numpy as np

from ..errors import InputFileError, ParameterError
from .common import check_out_file
from .main import cli


#: Longest demo perturbation experiment [s] (assumed: published ones last seconds to minutes; at
#: 500 Hz longer runs take minutes and gigabytes).
MAX_PERTURBATION_S = 600.0


def _fmt_matrix(A, unit: str, indent: str = "  ") -> str:
    A = np.asarray(A)
    rows = [f"[{A[i, 0]:11.5g} {A[i, 1]:11.5g} ]" for i in range(2)]
    return f"{indent}{rows[0]}\n{indent}{rows[1]}  {unit}"


def _fmt_pm(V, S, unit: str, indent: str = "  ") -> str:
    rows = [f"[{V[i, 0]:10.5g} +- {S[i, 0]:<9.3g} {V[i, 1]:10.5g} +- {S[i, 1]:<9.3g}]"
            for i in range(2)]
    return f"{indent}{rows[0]}\n{indent}{rows[1]}  {unit}"


def _modes_lines(label: str, m) -> list[str]:
    f_hz = m.modal_frequency / (2 * np.pi)
    return [f"  {label}: joint omega_n = {m.joint_frequency[0]:.4g}, {m.joint_frequency[1]:.4g} "
            f"rad/s, joint zeta = {m.joint_damping[0]:.4g}, {m.joint_damping[1]:.4g}; "
            f"modes (eig M^-1 R) omega = {m.modal_frequency[0]:.4g}, {m.modal_frequency[1]:.4g} "
            f"rad/s ({f_hz[0]:.3g}, {f_hz[1]:.3g} Hz), zeta = {m.modal_damping[0]:.4g}, "
            f"{m.modal_damping[1]:.4g}"]


def _parse_pair_deg(text: str, what: str) -> np.ndarray:
    try:
        v = [float(s) for s in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 2 or not all(np.isfinite(v)):
        raise ParameterError(f"{what}: expected two angles 'shoulder,elbow' [deg], got {text!r}")
    return np.radians(v)


@cli.group("viscoelasticity")
def viscoelasticity() -> None:
    """Human arm joint stiffness R and viscosity D (paper section 3.1, Figures 6-7).

    Entries are shipped TOML files or your own (same form; see
    viscoarm.human.library). Values: R [N m/rad], D [N m s/rad], postures in degrees on
    screen.
    """


@viscoelasticity.command("list")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def list_cmd(as_json: bool) -> None:
    """List the shipped viscoelasticity entries."""
    from ..human import list_entries, load_viscoelasticity
    entries = [load_viscoelasticity(n) for n in list_entries()]
    if as_json:
        click.echo(json.dumps([e.to_dict() for e in entries], indent=1))
        return
    for e in entries:
        post = ("-" if e.posture is None else
                f"({np.degrees(e.posture[0]):.0f}, {np.degrees(e.posture[1]):.0f}) deg")
        click.echo(f"{e.name:18s} {e.kind:15s} posture {post:16s} {e.citation}")


@viscoelasticity.command("show")
@click.argument("name")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def show_cmd(name: str, as_json: bool) -> None:
    """Show entry NAME (a shipped name or a .toml file): R, D, posture, segments, citation,
    and with segment data the hand stiffness and the arm's natural frequencies."""
    from ..human import ellipse, hand_stiffness, human_mass_matrix, load_viscoelasticity, loop_modes
    ve = load_viscoelasticity(name)
    extra, modes = {}, None
    if ve.arm is not None and ve.posture is not None:
        K = hand_stiffness(ve.posture, ve.R, ve.arm)
        modes = loop_modes(human_mass_matrix(ve.posture, ve.arm), ve.R, ve.D)
        extra = {"hand_stiffness_N_per_m": K.tolist(), "hand_ellipse": ellipse(K),
                 "modes": modes.to_dict()}
    if as_json:
        click.echo(json.dumps({**ve.to_dict(), **extra}, indent=1))
        return
    click.echo(f"{ve.name} ({ve.kind})")
    click.echo(f"  citation: {ve.citation}")
    if ve.source:
        click.echo(f"  source: {ve.source}")
    if ve.notes:
        click.echo(f"  notes: {ve.notes}")
    if ve.posture is not None:
        click.echo(f"  posture: shoulder {np.degrees(ve.posture[0]):.4g} deg, elbow "
                   f"{np.degrees(ve.posture[1]):.4g} deg")
    click.echo("  R (stiffness):\n" + _fmt_matrix(ve.R, "N m/rad", "    "))
    click.echo("  D (viscosity):\n" + _fmt_matrix(ve.D, "N m s/rad", "    "))
    if ve.segments is not None:
        click.echo("  segments: " + ", ".join(f"{k} = {v:g}" for k, v in ve.segments.items())
                   + "  (m, kg, kg m^2)")
    if extra:
        click.echo("  hand stiffness J^-T R J^-1 at the posture:\n"
                   + _fmt_matrix(extra["hand_stiffness_N_per_m"], "N/m", "    "))
        mj, mn, ang = extra["hand_ellipse"]
        click.echo(f"  ellipse: major {mj:.4g} N/m, minor {mn:.4g} N/m, major axis at "
                   f"{np.degrees(ang):.3g} deg")
        for line in _modes_lines("arm", modes):
            click.echo(line)


@viscoelasticity.command("scale")
@click.argument("name")
@click.option("--preset", default="paper", show_default=True,
              help="Robot parameter preset name or .toml file.")
@click.option("--q-robot", default="30,90", show_default=True,
              help="Robot posture 'shoulder,elbow' [deg].")
@click.option("--error", "err", default=0.05, show_default=True, type=float,
              help="Joint error bound [rad] for the drive-effort check.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def scale_cmd(name: str, preset: str, q_robot: str, err: float, as_json: bool) -> None:
    """Scale entry NAME to the robot: R_robot = S R S, D_robot = S D S with
    S = diag(sqrt(M_robot,ii / M_human,ii)), keeping each joint's natural frequency and
    damping ratio; prints both sets, the modes before/after and the drive effort."""
    from ..human import feedback_effort, load_viscoelasticity, scale_to_robot
    from .common import load_preset
    if not (np.isfinite(err) and err > 0):
        raise ParameterError(f"--error: expected a positive joint error bound [rad], got {err!r}")
    params = load_preset(preset)
    ve = load_viscoelasticity(name)
    sc = scale_to_robot(ve, params, _parse_pair_deg(q_robot, "--q-robot"))
    eff = feedback_effort(sc.R, params, error=err)
    if as_json:
        click.echo(json.dumps({**sc.to_dict(), "effort": eff.to_dict(), "preset": params.name},
                              indent=1))
        return
    qh, qr = np.degrees(sc.q_human), np.degrees(sc.q_robot)
    click.echo(f"{ve.name} -> robot '{params.name}'")
    click.echo(f"  method: {sc.method}")
    click.echo(f"  human posture ({qh[0]:.4g}, {qh[1]:.4g}) deg, robot posture "
               f"({qr[0]:.4g}, {qr[1]:.4g}) deg")
    click.echo(f"  M_human diag = {sc.M_human[0, 0]:.5g}, {sc.M_human[1, 1]:.5g}; M_robot diag = "
               f"{sc.M_robot[0, 0]:.5g}, {sc.M_robot[1, 1]:.5g} kg m^2; S = "
               f"{sc.S[0, 0]:.5g}, {sc.S[1, 1]:.5g}")
    click.echo("  human R:\n" + _fmt_matrix(ve.R, "N m/rad", "    "))
    click.echo("  human D:\n" + _fmt_matrix(ve.D, "N m s/rad", "    "))
    click.echo("  robot R:\n" + _fmt_matrix(sc.R, "N m/rad", "    "))
    click.echo("  robot D:\n" + _fmt_matrix(sc.D, "N m s/rad", "    "))
    for line in (_modes_lines("before (human)", sc.before) + _modes_lines("after (robot)", sc.after)
                 + _modes_lines("after, + joint friction B", sc.after_with_friction)):
        click.echo(line)
    hb, ha = sc.hand_before, sc.hand_after
    click.echo(f"  hand ellipse: human {hb[0]:.4g}/{hb[1]:.4g} N/m at {np.degrees(hb[2]):.3g} deg;"
               f" robot {ha[0]:.4g}/{ha[1]:.4g} N/m at {np.degrees(ha[2]):.3g} deg")
    click.echo(f"  drive effort for |e| <= {err:g} rad on both joints: torque "
               f"{eff.torque[0]:.4g}, {eff.torque[1]:.4g} N m; current {eff.current[0]:.3g}, "
               f"{eff.current[1]:.3g} A (limit {eff.current_limit[0]:g}, "
               f"{eff.current_limit[1]:g}); DA {eff.voltage[0]:.3g}, {eff.voltage[1]:.3g} V"
               + ("" if eff.within_limits else "  EXCEEDS A LIMIT"))


@viscoelasticity.command("estimate")
@click.argument("data", type=click.Path(dir_okay=False))
@click.option("--method", type=click.Choice(["ls", "kf", "ud"]), default="ls", show_default=True,
              help="Batch least squares, conventional or UD-factorised Kalman filter.")
@click.option("--inertia", default=None,
              help="Arm inertia 'M11,M12,M22' [kg m^2] (overrides the sidecar).")
@click.option("--estimate-inertia", is_flag=True, help="Estimate M11, M12, M22 as well.")
@click.option("--intercept", is_flag=True, help="Estimate a constant torque offset per joint.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def estimate_cmd(data: str, method: str, inertia: str | None, estimate_inertia: bool,
                 intercept: bool, as_json: bool) -> None:
    """Estimate R and D from the perturbation log DATA (CSV).

    \b
    Columns (header row, any order, extra columns ignored):
      t            s        sample time, strictly increasing
      dq1, dq2     rad      angle minus the unperturbed angle (shoulder, elbow)
      dqd1, dqd2   rad/s    velocity minus the unperturbed velocity
      dqdd1, dqdd2 rad/s^2  acceleration minus the unperturbed acceleration
      dtau1, dtau2 N m      perturbation torque applied to the arm at each joint
    Optional sidecar DATA with .json extension:
      {"inertia": [[M11, M12], [M12, M22]], "posture": [q1, q2], ...}  (kg m^2, rad)
    Model: dtau = M dqdd + D dqd + R dq (least squares over all samples, or a
    Kalman filter with a random-walk parameter model).
    """
    from ..human import estimate, read_log
    from ..human.logfile import parse_inertia
    M = parse_inertia(inertia) if inertia is not None else None    # options before files
    log = read_log(data)
    # finite but extreme values (e.g. 1e300) overflow inside the estimator: refuse them as bad
    # data before LAPACK sees an inf, instead of a traceback
    try:
        with np.errstate(over="raise", invalid="raise"):
            est = estimate(log, method=method, inertia=M, estimate_inertia=estimate_inertia,
                           intercept=intercept)
    except (FloatingPointError, np.linalg.LinAlgError) as exc:
        raise InputFileError(f"{data}: expected values the {method} estimator can handle, got a "
                             f"numerical failure ({exc})") from None
    if not np.all(np.isfinite(est.x)):
        raise InputFileError(f"{data}: expected data giving a finite estimate, got "
                             f"{est.x.tolist()!r}")
    truth = log.meta.get("truth") if isinstance(log.meta, dict) else None
    if as_json:
        out = est.to_dict()
        out["file"] = data
        if truth is not None:
            out["truth"] = truth
        click.echo(json.dumps(out, indent=1))
        return
    click.echo(f"{data}: {est.n_samples} samples, method {method}")
    click.echo("  R (stiffness) +- 1 std:\n" + _fmt_pm(est.R, est.R_std, "N m/rad", "    "))
    click.echo("  D (viscosity) +- 1 std:\n" + _fmt_pm(est.D, est.D_std, "N m s/rad", "    "))
    if est.M is not None:
        click.echo("  M (inertia):\n" + _fmt_matrix(est.M, "kg m^2", "    "))
    label = ("equation residual std" if method == "ls"
             else "filter measurement noise std (effective, see viscoarm.human.estimation)")
    click.echo(f"  {label}: {np.sqrt(est.noise_var[0]):.3g}, "
               f"{np.sqrt(est.noise_var[1]):.3g} N m")
    if truth is not None:
        tx = np.concatenate([np.ravel(truth["R"]), np.ravel(truth["D"])])
        rel = 100 * (est.x[:8] - tx) / tx
        click.echo("  vs truth in sidecar [%]: " + ", ".join(
            f"{n} {v:+.2f}" for n, v in zip(est.names[:8], rel)))


@viscoelasticity.command("simulate-perturbation")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False),
              help="CSV file to write (a .json sidecar is written beside it).")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0),
              help="Random seed.")
@click.option("--entry", default="shadmehr1994", show_default=True,
              help="Entry (name or .toml) giving the true R, D, posture and arm.")
@click.option("--duration", default=8.0, show_default=True, type=float, help="Length [s].")
def simulate_cmd(out: str, seed: int, entry: str, duration: float) -> None:
    """Write a demo perturbation log: a human-arm-sized two-link model with the entry's R and D,
    random torque pulses, noisy sensors (see viscoarm.human.perturbation)."""
    from ..human import PerturbationDesign, load_viscoelasticity, simulate_perturbation
    if not (np.isfinite(duration) and 0.1 < duration <= MAX_PERTURBATION_S):
        raise ParameterError(f"--duration: expected a time in (0.1, {MAX_PERTURBATION_S:g}] s, "
                             f"got {duration!r}")
    out_path = check_out_file(out, derived=lambda p: (p, p.with_suffix(".json")))
    ve = load_viscoelasticity(entry)          # a bad entry fails before the simulation
    log = simulate_perturbation(ve, seed=seed, design=PerturbationDesign(duration=duration))
    try:
        path = log.save(out_path)
    except OSError as exc:
        raise ParameterError(f"--out: expected a writable file, got {out!r} "
                             f"({type(exc).__name__}: {exc.strerror or exc})") from None
    click.echo(f"wrote {path} ({log.n_samples} samples) and {path.with_suffix('.json')}")
