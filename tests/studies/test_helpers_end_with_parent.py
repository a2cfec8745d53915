"""Helper processes end with the process that forked them, however it ends (kill -9 included):
else they block on their task queue for ever and, forked while a study held its folder's lock,
keep that lock, so that the study cannot be run again in its folder (found by killing a study
with -9: the rerun was refused, "in use by process N", until the helpers were killed by hand).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="helpers are forked on Linux (prctl)")

SCRIPT = r"""
import os, sys
from viscoarm.fileio import folder_lock
from viscoarm.report.drawing import FigureProcess
from viscoarm.studies.parallel import fork_helpers, helper_pool
with folder_lock(sys.argv[1]):
    drawer = FigureProcess()
    fork_helpers(2)
    pids = [p.pid for p in helper_pool(2)._processes.values()] + [drawer._proc.pid]
    print(" ".join(map(str, pids)), flush=True)
    sys.stdin.readline()          # killed here
"""


def _ended(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] == "Z"    # ended, not reaped yet
    except FileNotFoundError:
        return True


def test_a_killed_study_leaves_no_helper_and_no_lock(tmp_path):
    from viscoarm.fileio import folder_lock
    p = subprocess.Popen([sys.executable, "-c", SCRIPT, str(tmp_path / "out")],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    children = []
    try:
        children = [int(x) for x in p.stdout.readline().split()]
        assert len(children) == 3 and not any(_ended(c) for c in children)
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not all(_ended(c) for c in children):
            time.sleep(0.05)
        assert [c for c in children if not _ended(c)] == []
        with folder_lock(tmp_path / "out"):          # the folder is free again
            pass
    finally:
        for c in children:
            if not _ended(c):
                os.kill(c, signal.SIGKILL)
        if p.poll() is None:
            p.kill()


def test_die_with_parent_ends_a_process_whose_parent_is_gone_already():
    code = ("import os, sys; from viscoarm.studies.parallel import die_with_parent; "
            "die_with_parent(os.getppid() + 1); print('still here')")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 1 and "still here" not in p.stdout
