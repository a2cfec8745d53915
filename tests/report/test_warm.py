"""The warm path of reproduce (every stage cached: the study memo) against the full path."""
from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from viscoarm.report import reproduce
from viscoarm.report.warm import VOLATILE, memo_key, memo_path

pytestmark = pytest.mark.reproduce


def _static(res: dict) -> dict:
    """results.json without what changes from call to call."""
    out = {k: v for k, v in res.items() if k not in VOLATILE}
    out["study"] = dict(res["study"])
    bt = (res.get("beyond") or {}).get("best_tracking")
    if bt:       # its command names the model files by this folder's absolute path
        out["beyond"] = {**res["beyond"], "best_tracking": {**bt, "command": None}}
    return out


def _key(**kw):
    base = dict(preset="paper", seed=0, quick=True, viscoelasticity=None, trajectory=None,
                integrator=None, out=None)
    return memo_key(**{**base, **kw})


def test_warm_path_writes_what_the_full_path_writes(study_copy):
    """Two calls on the cached folder: one through the memo, one with the memo deleted (the
    full path: configuration, stage keys, build_results); the same document and page."""
    out, cold = study_copy
    assert not memo_path(out / "cache", _key(out=out)).is_file()   # a copy: not this folder's
    reproduce(out, quick=True)                      # the full path writes this folder's memo
    memo = memo_path(out / "cache", _key(out=out))
    assert memo.is_file()
    warm = reproduce(out, quick=True)
    assert all(s["status"] == "cached" for s in warm["stages"])
    warm_page = (out / "report.html").read_text()
    memo.unlink()
    full = reproduce(out, quick=True)
    assert memo.is_file()                           # written again by the full path
    assert all(s["status"] == "cached" for s in full["stages"])
    assert _static(warm) == _static(full) == _static(cold)
    bt = warm["beyond"]["best_tracking"]
    assert bt["command"] == full["beyond"]["best_tracking"]["command"]
    assert str(out.resolve()) in bt["command"]        # this folder's models, not the original's
    assert [s["key"] for s in warm["stages"]] == [s["key"] for s in full["stages"]]
    assert list(warm) == list(full)                 # the same key order in results.json
    assert json.loads((out / "results.json").read_text()) == full
    assert _page(out / "report.html") == _page(warm_page)


def _page(page) -> str:
    """report.html without the timings section and the date and wall time in its header."""
    text = page if isinstance(page, str) else page.read_text()
    text = re.sub(r'<h2 id="timings-h">.*?Total wall time of this run: [0-9.]+ s\.</p>', "",
                  text, flags=re.S)
    out = re.sub(r"&middot; [^&]* &middot; wall time [0-9.]+ s</p>", "", text)
    assert out != text and 'id="timings-h"' not in out
    return out


def test_warm_path_imports_no_model_learner_or_plotting(study_copy):
    out, _ = study_copy
    reproduce(out, quick=True)              # a copied folder: its own memo first (full path)
    code = ("import sys, json\n"
            "from viscoarm.cli.main import main\n"
            f"rc = main(['reproduce', '--quick', '--out', {str(out)!r}])\n"
            "heavy = sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'scipy', "
            "'sklearn', 'numba', 'matplotlib'})\n"
            "print(json.dumps([rc, heavy]))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    rc, heavy = json.loads(proc.stdout.strip().splitlines()[-1])
    assert rc == 0 and heavy == []
    res = json.loads((out / "results.json").read_text())
    assert {s["status"] for s in res["stages"]} == {"cached"}


def test_a_changed_stage_entry_sends_the_call_down_the_full_path(quick_study, study_copy):
    _, cold, _ = quick_study
    out, _ = study_copy
    (png,) = (out / "cache").glob("hand_path-*/figures/fig14_hand_path.png")
    png.write_bytes(png.read_bytes()[:-1] + b"\0")
    res = reproduce(out, quick=True)
    status = {s["id"]: s["status"] for s in res["stages"]}
    assert status.pop("hand_path") == "computed"
    assert set(status.values()) == {"cached"}
    assert _static(res)["hand_path"] == _static(cold)["hand_path"]


def test_memo_key_follows_every_input(tmp_path):
    k = _key()
    assert k == _key() and len(k) == 64
    others = [_key(seed=1), _key(quick=False), _key(integrator="ros2"), _key(preset="flexible"),
              _key(viscoelasticity="typical_posture"), _key(out=tmp_path)]
    assert len({k, *others}) == 1 + len(others)
    traj = tmp_path / "reach.csv"
    traj.write_text("t,theta1,theta2\n0,0.5,1.5\n")
    a = _key(trajectory=str(traj))
    traj.write_text("t,theta1,theta2\n0,0.5,1.6\n")          # same name, other content
    assert a != _key(trajectory=str(traj)) and a != k


@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "garbage", "folder"])
def test_a_memo_that_is_not_a_memo_sends_the_call_down_the_full_path(tmp_path, kind):
    """A FIFO, /dev/zero, broken JSON or a folder at the memo's name: read_memo says None at
    once (no blocking, no reading without end), so the call takes the full path."""
    import os
    from viscoarm.report.warm import read_memo
    key = "0" * 64
    p = memo_path(tmp_path, key)
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "dev-zero":
        os.symlink("/dev/zero", p)
    elif kind == "garbage":
        p.write_bytes(b'{"format": "viscoarm-study-memo", "key": ' + b"9" * 5000)
    else:
        p.mkdir()
    assert read_memo(tmp_path, key) is None
