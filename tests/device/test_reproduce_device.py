"""``viscoarm reproduce --device``: the study measured on the device, killed with SIGKILL and run
again.

Exactness: on a device whose RESET places the arm (``--reset teleport``) every run starts from
the same state whatever ran before, so a resumed study gives the same tables as an uninterrupted
one, bit for bit (tested on the paper's stages 2-3). On an arm that stays where it is
(``--reset hold``, hardware) the runs measured after the kill start from where the killed run
left the arm, within the move's tolerance of the start posture: such a run differs from the
uninterrupted study's as a re-measurement on a real arm does (a start 1e-6 rad away changes a
run's RMSE by up to 4 % in this closed loop, like another noise seed), so there the test checks
what resuming must keep: every run completed before the kill is taken from the journal, not
measured again, and the study finishes measured on the device.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from devicearms import device_sim

STUDY = ("import sys; from viscoarm.report.reproduce import reproduce; "
         "reproduce(sys.argv[1], quick=True, device=sys.argv[2], only=['c_sweep'])")


def _study(out: Path, url: str, *, kill_after: int | None = None, stage="c_sweep"):
    """Run the study in a process of its own; with ``kill_after``, SIGKILL it once that many
    runs of ``stage`` are in its journal. Returns the number of runs kept at the kill."""
    env = dict(os.environ, VISCOARM_LOOPBACK_ONLY="1")
    proc = subprocess.Popen([sys.executable, "-c", STUDY, str(out), url], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if kill_after is None:
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err
        return None
    end = time.monotonic() + 600
    while time.monotonic() < end and proc.poll() is None:
        done = list(out.glob(f"cache/journal/{stage}-*/run-*.done.json"))
        if len(done) >= kill_after:
            proc.send_signal(signal.SIGKILL)
            proc.communicate()
            return len(list(out.glob(f"cache/journal/{stage}-*/run-*.done.json")))
        time.sleep(0.005)
    proc.kill()
    raise AssertionError(f"the study ended before {kill_after} runs: {proc.communicate()}")


def _tables(out: Path) -> dict:
    r = json.loads((out / "results.json").read_text())
    return {"table3": r["table3"], "c_sweep": r["c_sweep"], "chosen_C": r["chosen_C"]}


def test_killed_and_rerun_on_a_teleport_device_gives_the_same_tables(tmp_path):
    with device_sim("heavy_elbow", reset="teleport") as (url, _):
        _study(tmp_path / "whole", url)
        kept = _study(tmp_path / "resumed", url, kill_after=2)
        assert 2 <= kept < 4 and not (tmp_path / "resumed" / "results.json").exists()
        _study(tmp_path / "resumed", url)
    assert _tables(tmp_path / "resumed") == _tables(tmp_path / "whole")
    res = json.loads((tmp_path / "resumed" / "results.json").read_text())
    assert res["device"]["stages"]["c_sweep"]["replayed"] == kept
    assert res["device"]["stages"]["c_sweep"]["measured"] == 4 - kept


@pytest.mark.reproduce
def test_reproduce_quick_on_a_hold_device_killed_half_way_resumes(tmp_path):
    """The whole quick study through the command line on a hold device (about 10 minutes: 657
    runs, each after a move to its start posture), killed during the generalisation study."""
    out = tmp_path / "study"
    env = dict(os.environ, VISCOARM_LOOPBACK_ONLY="1", MPLBACKEND="Agg")
    cmd = [sys.executable, "-c", "from viscoarm.cli.main import main; main()", "reproduce",
           "--quick", "--out", str(out)]
    with device_sim("heavy_elbow") as (url, _):
        proc = subprocess.Popen(cmd + ["--device", url], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 900
        kept = None
        while time.monotonic() < end and proc.poll() is None:
            if len(list(out.glob("cache/journal/generalisation-*/run-*.done.json"))) >= 20:
                proc.send_signal(signal.SIGKILL)
                proc.communicate()
                kept = len(list(out.glob("cache/journal/generalisation-*/run-*.done.json")))
                break
            time.sleep(0.02)
        assert kept is not None, proc.communicate()
        assert not (out / "results.json").exists()
        done = subprocess.run(cmd + ["--device", url], env=env, capture_output=True, text=True,
                              timeout=1500)
    assert done.returncode == 0, done.stderr[-2000:]
    res = json.loads((out / "results.json").read_text())
    assert res["complete"] and (out / "report.html").is_file()
    st = res["device"]["stages"]
    assert st["generalisation"]["replayed"] == kept            # the completed runs were kept
    assert st["generalisation"]["measured"] + kept == 326
    cached = [s["id"] for s in res["stages"] if s["status"] == "cached"]
    assert cached == ["viscoelasticity", "training", "c_sweep", "feedforward", "hand_path",
                      "operator"]
    assert all(st[s] is not None and st[s]["url"] == url for s in st)
    # this invocation's runs are exactly those of the stages it computed (every one of them on
    # the device: a simulated run inside a device study raises)
    assert res["device"]["measured"] + res["device"]["replayed"] == sum(
        st[s]["measured"] + st[s]["replayed"] for s in st if s not in cached)
    html = (out / "report.html").read_text()
    assert f"Measured on device {url}" in html
