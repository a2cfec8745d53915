"""Test arms served as devices (perturbed presets the client is not told about) and helpers.

``arms/heavy_elbow.toml`` and ``arms/soft_link.toml`` are the plants; the client drives them
with ``--preset paper`` (or a preset of its own). Served either in process
(:class:`~viscoarm.equipment.device_server.DeviceServer` in a thread) or as a ``viscoarm
device-sim`` subprocess, always ``--clock lockstep`` (simulated time: nothing depends on the
machine's speed) and, unless a test says otherwise, ``--reset hold`` (a RESET leaves the arm
where it is, as on hardware).
"""
from __future__ import annotations

import contextlib
import re
import subprocess
import sys
from pathlib import Path

from viscoarm.equipment.device_server import DeviceServer
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.params import load_params

ARMS = Path(__file__).parent / "arms"
ARM_FILES = {"heavy_elbow": ARMS / "heavy_elbow.toml", "soft_link": ARMS / "soft_link.toml"}


@contextlib.contextmanager
def serve(arm: str = "heavy_elbow", *, reset: str = "hold", seed: int = 3, **kw):
    """An in-process lockstep device serving test arm ``arm`` (a name of :data:`ARM_FILES` or a
    Params); yields the running :class:`DeviceServer`."""
    params = arm if not isinstance(arm, str) else load_params(ARM_FILES[arm])
    srv = DeviceServer(SimulatedArm(params, seed=seed), clock="lockstep", reset=reset,
                       **kw).start()
    try:
        yield srv
    finally:
        srv.stop()
        srv.close()


@contextlib.contextmanager
def device_sim(arm: str = "heavy_elbow", *, reset: str = "hold", seed: int = 3, extra=()):
    """``viscoarm device-sim --clock lockstep --reset RESET`` serving test arm ``arm`` in its own
    process; yields ``(url, process)``."""
    preset = str(ARM_FILES[arm]) if arm in ARM_FILES else arm
    proc = subprocess.Popen([sys.executable, "-c", "from viscoarm.cli.main import main; main()",
                             "device-sim", "--port", "0", "--clock", "lockstep", "--reset",
                             reset, "--seed", str(seed), "--preset", preset, *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        m = re.search(r"udp://127\.0\.0\.1:\d+", line)
        assert m, (line, proc.poll(), proc.stderr.read() if proc.poll() is not None else "")
        yield m.group(0), proc
    finally:
        if proc.poll() is None:
            proc.terminate()
        try:
            proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
