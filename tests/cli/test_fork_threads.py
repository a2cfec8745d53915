"""The commands that fork helper processes do so from a process of one thread, also when their
progress bars are shown on a terminal (rich's display refreshes on a thread of its own; a fork
copies whatever lock another thread holds, stderr's say, into the helper); so does the study's
drawing process (viscoarm.report.drawing), forked before the helpers.

Each check runs a fresh interpreter (helper pools live as long as their process) whose console
claims to be a terminal, and records the threads alive when the helper pool is first made.
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

SCRIPT = r"""
import json, sys, threading
import viscoarm.studies.parallel as P
real = P.helper_pool
seen = []
STOP = "--stop-at-fork" in sys.argv
if STOP:
    sys.argv.remove("--stop-at-fork")
def helper_pool(n):
    if n not in P._POOLS:
        seen.append([t.name for t in threading.enumerate()])
        if STOP:                      # the study need not run: stop it here (exit code 130)
            raise KeyboardInterrupt
    return real(n)
P.helper_pool = helper_pool
import viscoarm.report.drawing as Dr
real_init = Dr.FigureProcess.__init__
def init(self):
    seen.append(["drawing"] + [t.name for t in threading.enumerate()])
    real_init(self)
Dr.FigureProcess.__init__ = init
import rich.console
rich.console.Console.is_terminal = property(lambda self: True)
from viscoarm.cli.main import main
code = main(sys.argv[1:])
print("RESULT " + json.dumps({"code": code, "threads_at_fork": seen}), file=sys.__stderr__)
"""


def _threads_at_fork(tmp_path, *args, code=0):
    p = subprocess.run([sys.executable, "-c", SCRIPT, *args], capture_output=True, text=True,
                       timeout=600, cwd=tmp_path)
    lines = [ln for ln in p.stderr.splitlines() if "RESULT " in ln]     # after the bar's
    assert lines, p.stderr[-2000:]                                      # escape codes
    out = json.loads(lines[-1].split("RESULT ", 1)[1])
    assert out["code"] == code, p.stderr[-2000:]
    return out["threads_at_fork"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="helpers are forked on Linux")
def test_montecarlo_forks_its_helper_with_one_thread(tmp_path):
    seen = _threads_at_fork(tmp_path, "montecarlo", "--n", "40", "--workers", "2", "--json")
    assert seen == [["MainThread"]], seen


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="helpers are forked on Linux")
def test_reproduce_forks_its_helpers_with_one_thread(tmp_path):
    seen = _threads_at_fork(tmp_path, "reproduce", "--quick", "--jobs", "2", "--out",
                            str(tmp_path / "out"), "--stop-at-fork", code=130)
    assert seen == [["drawing", "MainThread"], ["MainThread"]], seen   # drawing process first
