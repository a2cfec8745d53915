"""``viscoarm device-sim``: the simulated arm served over the UDP bridge protocol (loopback).

Prints one line ``viscoarm device-sim: serving ... on udp://127.0.0.1:PORT`` on stdout when it is
ready (with ``--port 0`` the chosen port is in it), serves until SIGTERM, SIGINT or
``--duration``, then zeroes the outputs and prints a summary on stderr; exit code 0.
"""
from __future__ import annotations

import signal
import sys

import click

from ..errors import ParameterError
from .main import cli


@cli.command("device-sim")
@click.option("--port", type=click.IntRange(0, 65535), required=True,
              help="UDP port on the loopback interface (0: any free port, printed).")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Loopback address to bind (127.0.0.1 or ::1; nothing else is accepted).")
@click.option("--preset", default="paper", show_default=True,
              help="Parameter preset name or .toml file of the simulated arm.")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True,
              help="Seed of the encoder noise and of random transport faults.")
@click.option("--fault", "faults", multiple=True, metavar="KIND[:VALUE][,key=value...]",
              help="Inject a fault (repeatable): loss, delay, duplicate, reorder, glitch, freeze, "
                   "saturate; e.g. 'loss:0.3,at=1', 'glitch:800,joint=2' (docs/PROTOCOL.md).")
@click.option("--clock", type=click.Choice(["wall", "lockstep"]), default="wall",
              show_default=True,
              help="wall: device time is wall time, like hardware; lockstep: time advances only "
                   "on ADVANCE requests (simulated time).")
@click.option("--reset", "reset_mode", type=click.Choice(["teleport", "hold"]), default="teleport",
              show_default=True,
              help="teleport: RESET places the simulated arm at rest at q0; hold: like hardware, "
                   "RESET zeroes the outputs and clears faults but leaves the arm where it is "
                   "(the first RESET homes the counters at its q0).")
@click.option("--watchdog", "watchdog_ms", type=float, default=50.0, show_default=True,
              help="Device watchdog [ms]: outputs zeroed after this long without a command "
                   "(0 disables).")
@click.option("--duration", type=float, default=None,
              help="Stop after this many seconds (default: until killed).")
@click.option("--rt-priority", type=int, default=None,
              help="Serve under SCHED_FIFO at this priority, 1-99 (Linux, root or CAP_SYS_NICE).")
@click.option("--key", "key_path", type=click.Path(dir_okay=False), default=None,
              help="Shared key file: every packet must carry its MAC (docs/PROTOCOL.md).")
def device_sim(port, host, preset, seed, faults, clock, reset_mode, watchdog_ms, duration,
               rt_priority, key_path) -> int:
    """Serve the simulated arm as a device on udp://HOST:PORT (docs/PROTOCOL.md)."""
    import math

    from ..equipment.device_server import DeviceServer
    from ..equipment.faults import parse_fault
    from ..equipment.simulated import SimulatedArm
    from ..loop.realtime import set_rt_priority
    from .common import load_preset

    from ..equipment.udp import is_loopback
    if not is_loopback(host):
        raise ParameterError(f"--host: expected a loopback address (127.0.0.1, ::1), got {host!r}")
    if not math.isfinite(watchdog_ms) or watchdog_ms < 0:
        raise ParameterError(f"--watchdog: expected a number of milliseconds >= 0, "
                             f"got {watchdog_ms!r}")
    if duration is not None and (not math.isfinite(duration) or duration <= 0):
        raise ParameterError(f"--duration: expected a positive number of seconds, got {duration!r}")
    specs = [parse_fault(f) for f in faults]
    from ..equipment.packets import load_key
    key = load_key(key_path) if key_path is not None else None
    params = load_preset(preset)
    arm = SimulatedArm(params, seed=seed)      # DeviceServer warms its integrator up
    server = DeviceServer(arm, host=host, port=port, clock=clock, watchdog=watchdog_ms * 1e-3,
                          faults=specs, seed=seed, key=key, reset=reset_mode)
    try:
        set_rt_priority(rt_priority)
    except ParameterError:
        server.close()
        raise

    def _stop(signum, frame):   # noqa: ARG001
        server.stop()

    old = {s: signal.signal(s, _stop) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        fault_txt = f", faults {', '.join(faults)}" if faults else ""
        auth = ", authenticated" if key is not None else ""
        click.echo(f"viscoarm device-sim: serving SimulatedArm (preset {params.name}, clock "
                   f"{clock}, reset {reset_mode}, watchdog {watchdog_ms:g} ms{fault_txt}{auth}) on "
                   f"{server.url}")
        sys.stdout.flush()
        server.serve(duration)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        server.close()
    st = dict(server.stats, **{f"fault_{k}": v for k, v in server.transport.counts.items() if v})
    click.echo("viscoarm device-sim: stopped; " + ", ".join(f"{k} {v}" for k, v in st.items()),
               err=True)
    return 0
