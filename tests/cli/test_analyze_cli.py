"""``viscoarm analyze``: the printed and JSON analysis, the files of --out, and its errors."""
from __future__ import annotations

import json
import os

import pytest

pytest.importorskip("control")

from viscoarm.cli.main import main


def test_json_and_out_folder(tmp_path, capsys):
    out = tmp_path / "new" / "analysis"               # missing folders are made
    assert main(["analyze", "--modes", "0", "--json", "--out", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert sorted(p.name for p in out.iterdir()) == ["analysis.json", "bode.png", "nyquist.png"]
    assert json.loads((out / "analysis.json").read_text())["critical_k"] == res["critical_k"]
    assert res["posture_rad"] == pytest.approx([0.5235987755982988, 1.5707963267948966])
    assert set(res["loops"]) == {"feedback", "proposed"} and res["k"] == 0.3


def test_text_output_names_the_margins_and_the_critical_k(capsys):
    assert main(["analyze", "--modes", "0", "--k", "none"]) == 0
    text = capsys.readouterr().out
    assert "gain margin" in text and "critical k" in text
    assert "feedback loop (feedback alone)" in text and "inside the operator loop" not in text


@pytest.mark.parametrize("posture", ["100,100", "1e300,0", "0.5,3"])
def test_posture_outside_the_joint_limits_is_one_line_exit_2(capsys, posture):
    assert main(["analyze", "--posture", posture]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "posture" in err[0] and "joint limits" in err[0], err


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc (Linux)")
def test_out_folder_the_system_refuses_is_one_line_exit_2(capsys):
    assert main(["analyze", "--modes", "0", "--out", "/proc/viscoarm-nowhere/analysis"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("viscoarm: error: --out"), err
