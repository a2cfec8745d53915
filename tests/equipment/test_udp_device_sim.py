"""``viscoarm device-sim``: serves on loopback, stops cleanly on SIGTERM/SIGINT/--duration,
refuses bad options with one line and exit code 2."""
import re
import signal
import socket
import subprocess
import sys
import time

import pytest

from viscoarm.cli.main import main
from viscoarm.equipment.udp import LinkError, UdpEquipment

CMD = [sys.executable, "-c", "from viscoarm.cli.main import main; main()", "device-sim"]


@pytest.fixture(autouse=True)
def _loopback_only(monkeypatch):
    monkeypatch.setenv("VISCOARM_LOOPBACK_ONLY", "1")


def start(*args):
    proc = subprocess.Popen(CMD + list(args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    line = proc.stdout.readline()
    m = re.search(r"udp://127\.0\.0\.1:\d+", line)
    return proc, (m.group(0) if m else None), line


def finish(proc, timeout=5.0):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError("device-sim did not stop in time")
    return out, err


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_serves_then_stops_cleanly_on_signal(sig):
    proc, url, line = start("--port", "0", "--clock", "lockstep", "--fault", "delay:1,at=100")
    try:
        assert url, line
        assert "clock lockstep" in line and "delay:1,at=100" in line
        with UdpEquipment(url, timeout=0.5) as dev:
            assert dev.counts_per_rev == (16384, 4096) and dev.lockstep
            dev.reset(q0=(0.5, 1.5), seed=3)
            dev.write([1.0, 0.5])
            dev.wait_until(0.05)
            assert dev.read().t == 0.05
            t0 = time.perf_counter()
            proc.send_signal(sig)
            out, err = finish(proc)
            assert time.perf_counter() - t0 < 2.0
            assert proc.returncode == 0 and "Traceback" not in err
            assert re.search(r"stopped; requests \d+", err)
            with pytest.raises(LinkError):
                dev.read()                     # nobody home any more
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_duration_and_port_in_use():
    proc, url, line = start("--port", "0", "--duration", "0.5")
    try:
        assert url, line
        port = int(url.rsplit(":", 1)[1])
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", port))           # still in use while it serves
            raise AssertionError("port not held by device-sim")
        except OSError:
            pass
        finally:
            s.close()
        out, err = finish(proc, timeout=10)
        assert proc.returncode == 0 and "stopped" in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    try:
        code_out = subprocess.run(CMD + ["--port", str(s.getsockname()[1])], capture_output=True,
                                  text=True, timeout=30)
    finally:
        s.close()
    assert code_out.returncode == 2
    assert code_out.stderr.strip().startswith(
        "viscoarm: error: device port: expected a free UDP port")
    assert len(code_out.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("args, words", [
    ([], "--port"),
    (["--port", "-1"], "--port"),
    (["--port", "70000"], "--port"),
    (["--port", "x"], "--port"),
    (["--port", "0", "--host", "10.1.2.3"], "loopback"),
    (["--port", "0", "--host", "0.0.0.0"], "loopback"),
    (["--port", "0", "--preset", "nope"], "preset"),
    (["--port", "0", "--preset", "missing.toml"], "parameter file"),
    (["--port", "0", "--fault", "bogus"], "fault 'bogus'"),
    (["--port", "0", "--fault", "loss:2"], "p: expected"),
    (["--port", "0", "--fault", "glitch:joint=5"], "joint"),
    (["--port", "0", "--watchdog", "-1"], "--watchdog"),
    (["--port", "0", "--watchdog", "nan"], "--watchdog"),
    (["--port", "0", "--duration", "0"], "--duration"),
    (["--port", "0", "--duration", "inf"], "--duration"),
    (["--port", "0", "--seed", "-3"], "--seed"),
    (["--port", "0", "--clock", "sundial"], "--clock"),
    (["--port", "0", "--rt-priority", "0"], "priority"),
    (["--port", "0", "--rt-priority", "x"], "--rt-priority"),
])
def test_bad_options_one_line_exit_2(capsys, args, words):
    code = main(["device-sim"] + args)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("viscoarm: error:") and words in lines[0], err


def test_bad_preset_file_contents(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[arm]\nL1 = -1\n")
    assert main(["device-sim", "--port", "0", "--preset", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("viscoarm: error:") and len(err.strip().splitlines()) == 1
