"""The study's drawing process (viscoarm.report.drawing): the bytes it sends back are those this
process draws, a job's own error reaches the writer, what cannot be pickled or outlives the
process is drawn here, and the process ends with its parent (a study killed with -9),
removing its temporary files.

The whole-study check (a quick study with two jobs, whose figures are drawn there, against the
one-job study's files) is in test_reproduce_quick.py.
"""
from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="the drawing process is forked (Linux)")


def _figure(n: int):
    """A small figure with a constrained layout, a legend and text (module level: pickles)."""
    import matplotlib.pyplot as plt
    import numpy as np
    fig, ax = plt.subplots(figsize=(3, 2), constrained_layout=True)
    ax.plot(np.arange(n), np.sin(np.arange(n)), label=f"n = {n}")
    ax.set_xlabel("time [s]")
    ax.legend()
    return fig


def _fails(n: int):
    raise ValueError(f"no figure for {n}")


def _raw(n: int) -> bytes:
    return b"x" * n


def _slow_elsewhere(pid: int):
    """Blocks for a minute in any process but ``pid`` (the drawing process, not here)."""
    if os.getpid() != pid:
        time.sleep(60)
    return _figure(5)


@pytest.fixture
def drawer():
    from viscoarm.report.drawing import FigureProcess
    d = FigureProcess()
    yield d
    d.close()


def test_figures_come_back_as_the_bytes_drawn_here(drawer):
    from viscoarm.report.figures import png_bytes
    tickets = [drawer.submit(functools.partial(_figure, n)) for n in (5, 30, 12)]
    tickets.append(drawer.submit(functools.partial(_raw, 7)))        # bytes pass as they are
    assert all(t is not None for t in tickets)
    got = [drawer.output(t) for t in tickets]
    assert got[:3] == [png_bytes(_figure(n)) for n in (5, 30, 12)]
    assert got[0].startswith(b"\x89PNG") and got[3] == b"xxxxxxx"


def test_results_taken_out_of_order_still_match(drawer):
    a = drawer.submit(functools.partial(_raw, 1))
    b = drawer.submit(functools.partial(_raw, 2))
    assert drawer.output(b) == b"xx" and drawer.output(a) == b"x"


def test_a_jobs_own_error_is_raised_where_its_output_is_taken(drawer):
    t = drawer.submit(functools.partial(_fails, 3))
    with pytest.raises(ValueError, match="no figure for 3"):
        drawer.output(t)
    assert drawer.output(drawer.submit(functools.partial(_raw, 2))) == b"xx"  # still serving


def test_what_cannot_be_pickled_is_left_to_this_process(drawer):
    assert drawer.submit(lambda: _figure(5)) is None


def test_a_killed_drawing_process_costs_no_figure(drawer):
    from viscoarm.report.figures import png_bytes
    slow = drawer.submit(functools.partial(_slow_elsewhere, os.getpid()))
    queued = drawer.submit(functools.partial(_figure, 9))
    os.kill(drawer._proc.pid, signal.SIGKILL)
    t0 = time.monotonic()
    assert drawer.output(slow) == png_bytes(_figure(5))       # drawn here instead
    assert drawer.output(queued) == png_bytes(_figure(9))
    assert time.monotonic() - t0 < 50                         # not after the job's minute
    assert drawer.submit(functools.partial(_figure, 9)) is None    # gone: drawn here


def test_large_outputs_come_back_through_files_and_messages_stay_short(drawer):
    """Bytes travel by file; what goes through the pipe is short enough to be written at once,
    so a drawing process killed while it sends leaves no half message to wait for."""
    import pickle
    from viscoarm.report.drawing import MAX_MESSAGE, _portable
    t = drawer.submit(functools.partial(_raw, 20_000_000))
    assert drawer.output(t) == b"x" * 20_000_000
    assert os.listdir(drawer._folder) == []                    # taken: removed
    for text in ("y" * 100_000, "\U0001F600" * 100_000):   # an error's message is capped
        huge = _portable(ValueError(text))                  # (4 bytes a character in UTF-8)
        assert len(pickle.dumps(huge)) <= MAX_MESSAGE < 4096 and "ValueError" in str(huge)
    small = _portable(KeyError("k"))
    assert isinstance(small, KeyError)
    folder = drawer._folder
    drawer.close()
    assert not os.path.exists(folder)


def test_a_job_that_cannot_be_unpickled_over_there_is_run_here(drawer, monkeypatch):
    import types
    import viscoarm.report.drawing as D
    from viscoarm.report.figures import png_bytes
    late = types.FunctionType(_figure.__code__, globals(), "_late")
    late.__qualname__ = "_late"
    globals()["_late"] = late                          # a function made after the fork
    here = []
    real = D._bytes
    monkeypatch.setattr(D, "_bytes", lambda fn: here.append(fn) or real(fn))  # this process
    try:
        t = drawer.submit(functools.partial(late, 6))
        assert t is not None
        assert drawer.output(t) == png_bytes(_figure(6))
        assert len(here) == 1                          # drawn here, not over there
        assert drawer.output(drawer.submit(functools.partial(_raw, 3))) == b"xxx"
        assert len(here) == 1                          # the next job drawn there again
    finally:
        del globals()["_late"]


def test_close_ends_the_process(drawer):
    drawer.output(drawer.submit(functools.partial(_raw, 1)))
    drawer.close()
    assert not drawer._proc.is_alive()


SCRIPT = r"""
import sys
from viscoarm.report.drawing import FigureProcess
d = FigureProcess()
print(d._proc.pid, d._folder, flush=True)
sys.stdin.readline()
"""


def test_the_drawing_process_ends_with_a_killed_parent():
    p = subprocess.Popen([sys.executable, "-c", SCRIPT], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    try:
        pid, folder = p.stdout.readline().split()
        child = int(pid)
        os.kill(child, 0)                                     # alive while the parent is
        assert os.path.isdir(folder)
        p.kill()                                              # kill -9 of the study
        p.wait(timeout=30)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                with open(f"/proc/{child}/stat") as fh:
                    if fh.read().rsplit(")", 1)[1].split()[0] == "Z":   # ended, not reaped
                        break
            except FileNotFoundError:
                break
            time.sleep(0.1)
        else:
            os.kill(child, signal.SIGKILL)
            pytest.fail("the drawing process outlived its parent by 30 s")
        assert not os.path.exists(folder)                     # and it removed its files
    finally:
        if p.poll() is None:
            p.kill()


SECOND = r"""
import json, sys, threading
from pathlib import Path
import viscoarm.report.drawing as Dr
import viscoarm.report.reproduce  # noqa: F401
R = sys.modules["viscoarm.report.reproduce"]
from viscoarm.report import run_stages
from viscoarm.report.config import make_config
made, prepared = [], []
real = Dr.FigureProcess.__init__
def init(self):
    made.append(threading.active_count())
    real(self)
Dr.FigureProcess.__init__ = init
real_prepare = R._prepare_forks
R._prepare_forks = lambda cfg: prepared.append(1) or real_prepare(cfg)
cfg = make_config("paper", quick=True, n_jobs=2)
base = Path(sys.argv[1])
status = []
for folder in ("a", "a", "b"):   # a study, the same again (all cached), another (pool lives on)
    _, recs = run_stages(cfg, base / folder, only=["viscoelasticity"])
    status.append(recs[0]["status"])
figs = sorted(p.name for p in (base / "b").rglob("*.png"))
print(json.dumps({"made": made, "prepared": len(prepared), "status": status, "figs": figs,
                  "threads": threading.active_count()}))
"""


def test_start_up_work_only_for_a_study_that_computes_and_a_fork_only_from_one_thread(
        tmp_path):
    """The start-up work before the forks (imports, the compiled loop, the drawing process) is
    done only when a stage is to be computed; the drawing process is forked only from a
    process of one thread: after a first study its helper pool (and their threads) live on, so
    a second study in that process draws on its writer thread."""
    p = subprocess.run([sys.executable, "-c", SECOND, str(tmp_path)], capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    import json
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["status"] == ["computed", "cached", "computed"], out
    assert out["prepared"] == 2, out                            # not for the cached study
    assert out["made"] == [1] and out["threads"] > 1, out       # once, from one thread
    assert out["figs"] == ["fig06_viscoelasticity.png", "fig07_ellipses.png"], out


def test_no_drawing_process_where_it_cannot_be_made(monkeypatch):
    """No temporary folder or no semaphores (OSError making the process): the study goes on
    and draws on its writer thread."""
    import threading
    import viscoarm.report.drawing as D
    import viscoarm.report.reproduce  # noqa: F401
    from viscoarm.report.config import make_config
    R = sys.modules["viscoarm.report.reproduce"]

    def refuse(self):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(D.FigureProcess, "__init__", refuse)
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    assert R._prepare_forks(make_config("paper", quick=True, n_jobs=2)) is None
