"""``viscoarm identify``: identify the user's arm from a device or from logs, write a preset.

    viscoarm identify --device udp://HOST:PORT --out my_arm.toml [--preset P] [--json]
    viscoarm identify --log fit.ticks.jsonl --log val.ticks.jsonl --out my_arm.toml
    viscoarm identify ... --montecarlo mc.toml

With ``--device`` it runs its own excitation (logged beside ``--out``: ``OUT.fit.ticks.jsonl``
and ``OUT.validation.ticks.jsonl``); with ``--log`` it takes tick logs or run CSVs. It prints
the identified values with their standard errors, the flexible mode's verdict and the
free-run validation (NRMSE per joint), and writes the preset (and the Monte Carlo
configuration) atomically; a failure writes neither.
"""
from __future__ import annotations

from pathlib import Path

import click

from ..errors import ParameterError
from .common import check_out_file, echo_json, load_preset
from .main import cli


#: Reply timeout for a lockstep (simulated-time) device [s] (assumed: a loaded host may take
#: milliseconds to answer; the 4 ms of a real-time link would fault for nothing).
LOCKSTEP_TIMEOUT = 0.5


@cli.command("identify")
@click.option("--device", default=None, help="udp://HOST:PORT of the arm (runs an excitation).")
@click.option("--log", "logs", multiple=True, type=click.Path(dir_okay=False),
              help="Tick log (.jsonl) or run CSV to identify from (repeatable; mutually "
                   "exclusive with --device).")
@click.option("--out", required=True, help="Identified preset TOML to write (base = the "
                                           "--preset, plus the identified fields).")
@click.option("--preset", default="paper", show_default=True,
              help="The preset the identification starts from: scale (joint 1's chain gain), "
                   "geometry, limits, and everything not identified.")
@click.option("--montecarlo", "mc_out", default=None,
              help="Also write a Monte Carlo config (viscoarm montecarlo --config) drawing the "
                   "identified fields with their standard errors.")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True,
              help="Seed of the excitation's phases (and of a simulated device's noise).")
@click.option("--name", default=None, help="name of the identified preset (default: from --out).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
def identify_cmd(device, logs, out, preset, mc_out, seed, name, as_json) -> int:
    """Identify the arm's inertia (per joint, over the chain gain), friction, dead zone, encoder
    noise and link 2's mode; write a preset that --preset loads (docs/IDENTIFICATION.md)."""
    from ..fileio import atomic_write_text
    from ..identification.preset import montecarlo_text, preset_text
    from ..params import list_presets

    if (device is None) == (not logs):
        raise ParameterError(f"--device/--log: expected exactly one of --device URL or --log "
                             f"FILE..., got {'both' if device else 'neither'}")
    out_path = check_out_file(out)
    if out_path.suffix != ".toml":
        raise ParameterError(f"--out: expected a .toml file name, got {out!r}")
    mc_path = check_out_file(mc_out, "--montecarlo")
    if mc_path is not None and mc_path.suffix != ".toml":
        raise ParameterError(f"--montecarlo: expected a .toml file name, got {mc_out!r}")
    if mc_path is not None and mc_path.resolve() == out_path.resolve():
        raise ParameterError(f"--montecarlo: expected a file other than --out, got {mc_out!r}")
    params = load_preset(preset)
    # the written preset names a shipped base and every field that differs from it
    base_name = preset if preset in list_presets() else "paper"
    name = name or out_path.stem
    if device is not None:
        ident, log_paths = _from_device(device, params, out_path, seed, name)
    else:
        from ..studies.identification import identify_logs
        ident, log_paths = identify_logs(logs, params, name=name), [Path(p) for p in logs]
    text = preset_text(ident, name=name, base_name=base_name)
    mc = montecarlo_text(ident, out_path) if mc_path is not None else None
    atomic_write_text(out_path, text)
    if mc is not None:
        atomic_write_text(mc_path, mc)
    result = ident.to_dict()
    result.update(preset=str(out_path), montecarlo=None if mc_path is None else str(mc_path),
                  logs=[str(p) for p in log_paths], base=base_name)
    if as_json:
        echo_json(result)
    else:
        _print(ident, out_path, mc_path, log_paths)
    return 0


def _from_device(url: str, params, out_path: Path, seed: int, name: str):
    from ..equipment.udp import LinkError, UdpEquipment
    from ..studies.identification import identify_device

    cpr = tuple(params.equipment.encoder_counts)
    try:             # HELLO: counts per revolution checked before anything is written
        dev = UdpEquipment(url, counts_per_rev=cpr)
    except LinkError as exc:
        detail = str(exc).split(": ", 1)[-1]
        raise ParameterError(f"device {url}: expected a device answering HELLO, got: {detail}")
    if dev.lockstep:     # simulated time: no deadline, so wait longer for each reply
        dev.timeout = LOCKSTEP_TIMEOUT
    try:
        prefix = str(out_path.with_suffix(""))
        return identify_device(dev, params, log_prefix=prefix, seed=seed, name=name)
    finally:
        dev.close()


def _print(ident, out_path, mc_path, log_paths) -> None:
    echo = click.echo
    echo(f"identified from {', '.join(str(p) for p in log_paths)}")
    echo(f"  fit: {ident.n_fit} ticks, validation: {ident.n_validation} ticks "
         f"({', '.join(ident.sources)})")
    echo("voltage level (scale-free):")
    for q, d in ident.voltage_level().items():
        echo(f"  {q:<10s} {d['value']:12.6g} +- {d['std_error']:.3g}")
    echo("preset fields (joint 1's chain gain kept: the scale):")
    for key, (value, se) in ident.fields.items():
        if isinstance(value, tuple):
            txt = ", ".join(f"{v:.6g} +- {s:.2g}" for v, s in zip(value, se))
        else:
            txt = f"{value:.6g} +- {se:.2g}"
        echo(f"  {key:<26s} {txt}")
    echo(f"link 2: {ident.mode.statement}")
    echo(f"encoder noise ({ident.noise.method}): {ident.noise.std[0]:.3g}, "
         f"{ident.noise.std[1]:.3g} counts" + "".join(f"; {n}" for n in ident.noise.notes))
    v = ident.validation
    echo(f"free-run validation on unseen excitation: NRMSE link 1 {100 * v.nrmse[0]:.1f} %, "
         f"link 2 {100 * v.nrmse[1]:.1f} % ({v.n_windows} windows of {v.window:g} s)")
    echo(f"wrote {out_path}" + (f" and {mc_path}" if mc_path is not None else ""))
