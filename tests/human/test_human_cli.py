"""``viscoarm viscoelasticity`` commands, and bad input -> one line, exit code 2."""
import json

import numpy as np
import pytest

from viscoarm.cli.main import main


def run(capsys, *args):
    code = main(["viscoelasticity", *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_list_show_scale(capsys):
    code, out, _ = run(capsys, "list")
    assert code == 0 and "shadmehr1994" in out and "typical_posture" in out
    code, out, _ = run(capsys, "show", "shadmehr1994")
    assert code == 0 and "67.314" in out and "245.57" in out and "N m/rad" in out
    code, out, _ = run(capsys, "scale", "shadmehr1994", "--json")
    d = json.loads(out)
    np.testing.assert_allclose(d["R"], [[0.49, 0.093], [0.093, 0.117]], rtol=0.015)
    assert d["q_robot_deg"] == pytest.approx([30, 90]) and d["effort"]["within_limits"]
    code, out, _ = run(capsys, "scale", "shadmehr1994")
    assert code == 0 and "before (human)" in out and "after (robot)" in out and "DA" in out


def test_simulate_then_estimate(capsys, tmp_path):
    f = tmp_path / "demo.csv"
    code, out, _ = run(capsys, "simulate-perturbation", "--out", str(f), "--seed", "3",
                       "--duration", "4")
    assert code == 0 and f.is_file() and f.with_suffix(".json").is_file()
    for method in ("ls", "ud"):
        code, out, _ = run(capsys, "estimate", str(f), "--method", method, "--json")
        assert code == 0
        d = json.loads(out)
        np.testing.assert_allclose(d["R"], [[15, 6], [6, 16]], rtol=0.05)
        np.testing.assert_allclose(d["D"], [[2.3, 0.9], [0.9, 2.4]], rtol=0.05)
        assert np.all(np.array(d["R_std"]) > 0)
    code, out, _ = run(capsys, "estimate", str(f))
    assert code == 0 and "+-" in out and "vs truth" in out


def test_estimate_help_documents_columns(capsys):
    code, out, _ = run(capsys, "estimate", "--help")
    assert code == 0
    for col in ("dq1, dq2", "dqd1, dqd2", "dqdd1, dqdd2", "dtau1, dtau2", "inertia"):
        assert col in out


ENTRY = """citation = "mine"
[R]
unit = "N m/rad"
matrix = {R}
[D]
unit = "N m s/rad"
matrix = [[1.0, 0.0], [0.0, 1.0]]
"""


@pytest.mark.parametrize("R, words", [
    ("[[1.0, 3.0], [3.0, 1.0]]", "eigenvalues (-2, 4)"),
    ("[[1.0, 0.5], [0.0, 1.0]]", "symmetric"),
    ("[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]", "2x2"),
])
def test_bad_matrix_file_exit_2(capsys, tmp_path, R, words):
    p = tmp_path / "bad.toml"
    p.write_text(ENTRY.format(R=R))
    for cmd in ("show", "scale"):
        code, out, err = run(capsys, cmd, str(p))
        assert code == 2 and out == ""
        assert err.startswith("viscoarm: error: R in bad.toml") and words in err
        assert err.count("\n") == 1


def test_bad_log_exit_2(capsys, tmp_path):
    p = tmp_path / "lab.csv"
    p.write_text("t,dq1,dq2,dqd1,dqdd1,dqdd2,dtau1,dtau2\n" + "0,0,0,0,0,0,0,0\n" * 12)
    code, _, err = run(capsys, "estimate", str(p))
    assert code == 2 and "missing column 'dqd2'" in err and err.count("\n") == 1
    rows = "\n".join(f"{0.01 * k},0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8" for k in range(12))
    p.write_text("t,dq1,dq2,dqd1,dqd2,dqdd1,dqdd2,dtau1,dtau2\n" + rows.replace("0.7", "nan", 1)
                 + "\n")
    code, _, err = run(capsys, "estimate", str(p))
    assert code == 2 and "row 1 column dtau1: expected a finite number" in err
    code, _, err = run(capsys, "estimate", str(tmp_path / "none.csv"))
    assert code == 2 and err.startswith("viscoarm: error:")


def test_bad_options_exit_2(capsys, tmp_path):
    code, _, err = run(capsys, "scale", "shadmehr1994", "--q-robot", "30")
    assert code == 2 and "--q-robot" in err
    code, _, err = run(capsys, "show", "nonexistent")
    assert code == 2 and "expected one of" in err
    f = tmp_path / "d.csv"
    run(capsys, "simulate-perturbation", "--out", str(f), "--duration", "1")
    code, _, err = run(capsys, "estimate", str(f), "--inertia", "1,2")
    assert code == 2 and "three numbers" in err
    code, _, err = run(capsys, "estimate", str(f), "--method", "svd")
    assert code == 2
