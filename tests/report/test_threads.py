"""A study imports matplotlib on its main thread before its writer thread starts (and, with no
progress reporter and one job, starts no other thread).

The writer thread's ``matplotlib.use("Agg")`` calls ``pyplot.switch_backend`` when pyplot is in
``sys.modules``, also when another thread is still importing it: the linear-analysis stage's
python-control imports pyplot on the main thread, and a background import of python-control
did too (measured: stage 1 failed with "partially initialized module 'matplotlib.pyplot' has no
attribute 'switch_backend'" in fresh processes; a test process with pyplot imported already never
shows it). So the check runs in a fresh interpreter, and it also checks the order itself:
when the writer thread starts, pyplot is imported and initialised.
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.reproduce

SCRIPT = r"""
import json, sys, threading
from pathlib import Path
started = []
real_start = threading.Thread.start
def start(self):
    plt = sys.modules.get("matplotlib.pyplot")
    ready = plt is not None and not getattr(plt.__spec__, "_initializing", False)
    started.append([self.name, ready])
    return real_start(self)
threading.Thread.start = start
from viscoarm.report import run_stages
from viscoarm.report.config import make_config
_, recs = run_stages(make_config("paper", quick=True, n_jobs=1), Path(sys.argv[1]),
                     only=["viscoelasticity", "linear_analysis"])
print(json.dumps({"stages": {r["id"]: [r["status"], r["error"]] for r in recs},
                  "threads": started}))
"""


def test_a_fresh_study_draws_its_first_figure_while_python_control_loads(tmp_path):
    pytest.importorskip("control")     # else stage 8 is skipped and imports no pyplot
    p = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["stages"]["viscoelasticity"] == ["computed", None], out["stages"]
    assert all(s == ["computed", None] for s in out["stages"].values()), out["stages"]
    assert out["threads"] and all(n.startswith("viscoarm-writer") for n, _ in out["threads"]), \
        out["threads"]
    assert all(ready for _, ready in out["threads"]), out["threads"]   # pyplot imported first
