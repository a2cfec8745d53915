"""``viscoarm train``: learn the SVR feedforward from data logged under PD control."""
from __future__ import annotations

import math

import click

from ..errors import ParameterError
from .common import check_out_file, echo_json, load_preset, load_trajectory, parse_pair
from .main import cli


def _device_runner(url, key_path, params, quiet: bool):
    """The runner of ``--device URL`` (connected: a device that does not answer, or reports
    other counts per revolution than the preset, is a one-line error before any voltage), or
    None."""
    if url is None:
        if key_path is not None:
            raise ParameterError("--key: expected only with --device, got it without")
        return None
    from ..equipment.packets import load_key
    from ..equipment.udp import parse_device_url
    from ..loop.device import DeviceRunner
    parse_device_url(url)
    key = load_key(key_path) if key_path is not None else None
    say = None if quiet else (lambda line: click.echo(f"viscoarm train: {line}"))
    runner = DeviceRunner(url, params, key=key, report=say)
    runner.link()
    return runner


def _make_folder(path, what: str) -> None:
    """Create the folder of an output file (the writers need it to exist)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"{what}: expected a path in a folder that can be created, got "
                             f"{str(path)!r} ({exc.strerror or exc.__class__.__name__})") from None


@cli.command("train")
@click.option("--features", type=click.Choice(["paper", "extended", "mechanical"]),
              default="mechanical", show_default=True,
              help="paper: (theta_i, omega_i) per link (section 4.2); extended: cos/sin theta2, "
              "both velocities and accelerations; mechanical: the mechanical model's voltage "
              "and the link's velocity (needs --target residual).")
@click.option("--target", "target", type=click.Choice(["residual", "voltage"]), default="residual",
              show_default=True, help="residual: learn what the mechanical model misses (best "
              "on unseen trajectories); voltage: the whole voltage, as the paper.")
@click.option("--data", type=click.Choice(["excitation", "target", "both"]), default="excitation",
              show_default=True, help="Training runs: an excitation set of reaches, the target "
              "trajectory (the paper), or both.")
@click.option("--C", "C_text", default="0.1", show_default=True,
              help="SVR C, one value or 'link1,link2' (> 0).")
@click.option("--epsilon", "eps_text", default="0.01", show_default=True,
              help="SVR epsilon [V], one value or 'link1,link2'.")
@click.option("--gamma", default="paper", show_default=True,
              help="Kernel width rule: paper (eq. 45), scale, or a positive number.")
@click.option("--gate", type=click.Choice(["density", "none"]), default="density",
              show_default=True, help="Out-of-distribution gate (viscoarm.learning.gate): "
              "density shrinks the learned output to the base model where the training data "
              "does not support the input; none uses it everywhere (the paper's learner).")
@click.option("--trajectory", type=click.Path(dir_okay=False), default=None,
              help="Target trajectory CSV (t, theta1, theta2); default: the default reach.")
@click.option("--preset", default="paper", show_default=True, help="Preset name or TOML file.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option("--fc", type=click.FloatRange(min=0, min_open=True), default=10.0,
              show_default=True, help="RC cut-off of link 2's velocity [Hz] (assumed).")
@click.option("--dataset-out", default=None, help="Also save the training dataset (CSV + JSON).")
@click.option("--out", required=True, help="Model file to write (.npz).")
@click.option("--device", default=None, metavar="URL",
              help="udp://HOST:PORT: log the PD runs on that device (the plant; --preset is the "
                   "controller's model), each started by a supervised move to its start "
                   "posture on an arm that stays where it is.")
@click.option("--key", "key_path", type=click.Path(dir_okay=False), default=None,
              help="Shared key file of a device that authenticates (with --device).")
@click.option("--json", "as_json", is_flag=True)
def train_cmd(features, target, data, C_text, eps_text, gamma, gate, trajectory, preset, seed,
              fc, dataset_out, out, device, key_path, as_json):
    """Log PD runs on the simulated arm (or a device), fit the SVR feedforward, write a model
    file."""
    from ..learning.dataset import concat
    from ..learning.features import mechanical_coefficients
    from ..learning.modelfile import gate_summary, save_model
    from ..learning.residual import residual_targets
    from ..learning.svr import SVRFeedforward, from_dataset
    from ..studies.excitation import (KEEP_EVERY, excitation_design, excitation_integrator,
                                      excitation_trajectories)
    from ..studies.training import collect_training_data

    params = load_preset(preset)
    out_path = check_out_file(out)
    ds_path = (check_out_file(dataset_out, "--dataset-out",
                              derived=lambda p: (p, p.with_suffix(".json")))
               if dataset_out else None)
    if not math.isfinite(fc):
        raise ParameterError(f"--fc: expected a positive cut-off frequency [Hz], got {fc!r}")
    C = parse_pair(C_text, "--C", positive=True)
    eps = parse_pair(eps_text, "--epsilon")
    if min(eps) < 0:
        raise ParameterError(f"--epsilon: expected a number >= 0 [V], got {eps_text!r}")
    if gamma not in ("paper", "scale"):
        try:
            g = float(gamma)
        except ValueError:
            g = float("nan")
        if not (g > 0 and math.isfinite(g)):
            raise ParameterError(f"--gamma: expected paper, scale or a positive number, got "
                                 f"{gamma!r}")
        gamma = g
    if features == "mechanical" and target != "residual":
        raise ParameterError("--features: expected paper or extended with --target voltage "
                             "(the mechanical features serve the residual learner), got "
                             "mechanical")
    traj = load_trajectory(trajectory, params)
    resid = target == "residual"
    runner = _device_runner(device, key_path, params, as_json)
    try:
        parts = []                              # the target as the paper logs it, the excitation
        if data in ("excitation", "both"):      # set through the fused loop (many short runs)
            parts.append(collect_training_data(
                params, excitation_trajectories(params), seed=seed, fc_link2=fc, engine="auto",
                integrator=excitation_integrator(params),
                derivatives="zero-phase" if resid else "causal", keep_every=KEEP_EVERY,
                runner=runner))
        if data in ("target", "both"):
            parts.append(collect_training_data(params, [traj], seed=seed + 1000, fc_link2=fc,
                                               derivatives="zero-phase" if resid else "causal",
                                               runner=runner))
        device_info = runner.describe() if runner is not None else None
    finally:
        if runner is not None:
            runner.close()
    trajs = ((excitation_trajectories(params) if data != "target" else [])
             + ([traj] if data != "excitation" else []))
    ds = parts[0] if len(parts) == 1 else concat(parts)
    if ds_path is not None:
        _make_folder(ds_path, "--dataset-out")
        ds.save(ds_path)
    X, y = from_dataset(ds)
    extra = {}
    if resid:
        y = residual_targets(ds, params)
        extra["anchor"] = True
        if features == "mechanical":
            extra["mechanical"] = tuple(mechanical_coefficients(params).tolist())
    model = SVRFeedforward(features=features, C=C, epsilon=eps, gamma=gamma, gate=gate,
                           **extra).fit(X, y)
    meta = {"target": target, "data": data, "trajectories": [t.name for t in trajs],
            "preset": params.name, "seed": seed, "fc_link2": fc, "n_samples": len(ds),
            "derivatives": "zero-phase" if resid else "causal", "gate": gate_summary(model)}
    if data != "target":
        meta["excitation"] = excitation_design()
    if runner is not None:
        meta["device"] = {k: device_info[k] for k in ("url", "lockstep", "hold",
                                                      "counts_per_rev", "measured")}
    _make_folder(out_path, "--out")
    path = save_model(model, out_path, meta=meta)
    summary = {"model": str(path), **meta, "features": features, "C": list(C),
               "epsilon": list(eps), "gamma": gamma, "n_support": model.n_support_.tolist(),
               "gate_settings": {"kind": gate, "quantile": model.gate_quantile,
                                 "ratio": model.gate_ratio, "scope": model.gate_scope,
                                 "bandwidth": (model.gate_bandwidth_.tolist()
                                               if gate != "none" else None),
                                 "levels": (model.gate_levels_.tolist()
                                            if gate != "none" else None)}}
    if as_json:
        echo_json(summary)
    else:
        click.echo(f"wrote {path}: {target} SVR, {features} features, C = {C}, trained on "
                   f"{len(ds)} samples of {len(trajs)} run(s); support vectors "
                   f"{model.n_support_.tolist()}")
        click.echo(f"gate: {gate_summary(model)}")
    return 0
