"""``viscoarm simulate``: open loop from a voltage profile, PD on a trajectory, bad input."""
from __future__ import annotations

import json

import numpy as np
import pytest

from viscoarm.cli.main import main
from viscoarm.equipment import chain, counts_to_angle
from viscoarm.loop.run import Run
from viscoarm.params import load_params

P = load_params("paper")


def _profile(tmp_path, text, name="volts.csv"):
    f = tmp_path / name
    f.write_text(text)
    return f


PROFILE = "t,v1,v2\n0,0,0\n0.1,1.5,0.8\n0.305,-1.0,-0.5\n0.5,0,0\n"


def test_open_loop_run(tmp_path, capsys):
    f = _profile(tmp_path, PROFILE)
    code = main(["simulate", "--voltages", str(f), "--modes", "0", "--seed", "5",
                 "--out", str(tmp_path / "runs" / "open")])
    assert code == 0
    assert "wrote" in capsys.readouterr().out
    run = Run.load(tmp_path / "runs" / "open")
    np.testing.assert_allclose(run.t, np.arange(51) * 0.01, atol=1e-12)
    # zero-order hold of the profile on the 10 ms grid (0.305 s takes effect at 0.31 s)
    expect = np.zeros((51, 2))
    expect[10:31] = [1.5, 0.8]
    expect[31:50] = [-1.0, -0.5]
    np.testing.assert_array_equal(run.volts, expect)
    _, tau, _ = chain.motor_torque(run.volts, P.equipment)
    np.testing.assert_allclose(run.tau, tau, rtol=1e-15)
    np.testing.assert_array_equal(run.q, counts_to_angle(run.counts, (16384, 4096)))
    assert np.all(np.isnan(run.ref))
    # the arm starts at rest at (30, 90) deg and moves once the command leaves the dead zone
    np.testing.assert_allclose(run.q_true[0], np.radians([30.0, 90.0]))
    assert np.all(run.q_true[:11] == run.q_true[0])
    assert np.abs(run.q_true[30] - run.q_true[10]).min() > 1e-3
    meta = json.loads((tmp_path / "runs" / "open.json").read_text())
    assert meta["mode"] == "open-loop" and meta["seed"] == 5 and meta["version"] == "0.1.0"
    assert meta["params"]["arm"]["n_modes"] == 0 and meta["rmse"] == [None, None]
    assert meta["params"]["equipment"]["Kt"] == [0.38, 0.0234]


def test_open_loop_same_seed_same_file(tmp_path):
    f = _profile(tmp_path, PROFILE)
    outs = []
    for i, seed in enumerate((1, 1, 2)):
        assert main(["simulate", "--voltages", str(f), "--seed", str(seed),
                     "--out", str(tmp_path / f"r{i}")]) == 0
        outs.append((tmp_path / f"r{i}.csv").read_text())
    assert outs[0] == outs[1]
    assert outs[0] != outs[2]


def test_open_loop_time_offset_and_dt(tmp_path):
    f = _profile(tmp_path, "t,v2,v1,comment\n2.0,0.5,1,a\n2.004,0,2,b\n2.01,0,0,c\n")
    assert main(["simulate", "--voltages", str(f), "--dt", "0.002", "--modes", "0",
                 "--q0", "0", "1", "--out", str(tmp_path / "o")]) == 0
    run = Run.load(tmp_path / "o")
    np.testing.assert_array_equal(run.volts[:, 0], [1, 1, 2, 2, 2, 0])
    np.testing.assert_array_equal(run.volts[:, 1], [0.5, 0.5, 0, 0, 0, 0])
    assert run.meta["t_offset"] == 2.0 and run.meta["dt"] == 0.002
    np.testing.assert_allclose(run.q_true[0], [0.0, 1.0])


def test_pd_default_trajectory(tmp_path, capsys):
    assert main(["simulate", "--pd", "--modes", "0", "--out", str(tmp_path / "pd")]) == 0
    out = capsys.readouterr().out
    assert "RMSE" in out
    run = Run.load(tmp_path / "pd")
    assert len(run.t) == 601 and run.meta["trajectory"] == "default"
    np.testing.assert_allclose(run.ref[0], np.radians([30.0, 90.0]), atol=1e-12)
    # a 3 Hz PD on the 6 cm reach: errors of a few mrad, far below the 0.1-0.4 rad excursion
    excursion = np.ptp(run.ref, axis=0)
    assert np.all(run.rmse() < 0.05 * excursion)
    assert np.all(run.rmse() > 0)
    ctrl = run.meta["controller"]
    assert ctrl["kind"] == "pd" and ctrl["fc"] == 10.0
    # m_hat (2 pi 3 Hz)^2 with m_hat = 1.1696e-2, 5.353e-4 kg m^2 (eq. 57)
    np.testing.assert_allclose(ctrl["kp"], [4.156, 0.1902], rtol=1e-3)


def test_pd_with_gains_and_trajectory_file(tmp_path):
    t = np.arange(0, 1.0001, 0.01)
    s = np.clip(t / 0.8, 0, 1)
    th1 = 0.5 + 0.1 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    lines = ["t,theta1,theta2"] + [f"{a:.17g},{b:.17g},1.2" for a, b in zip(t, th1)]
    traj = tmp_path / "traj.csv"
    traj.write_text("\n".join(lines) + "\n")
    args = ["simulate", "--pd", "--trajectory", str(traj), "--modes", "0", "--out"]
    assert main(args + [str(tmp_path / "soft"), "--kp", "0.5", "0.05",
                        "--kd", "0.05", "0.004"]) == 0
    assert main(args + [str(tmp_path / "stiff"), "--kp", "8", "0.4", "--kd", "0.4", "0.02"]) == 0
    soft, stiff = Run.load(tmp_path / "soft"), Run.load(tmp_path / "stiff")
    assert soft.meta["controller"]["kp"] == [0.5, 0.05]
    assert soft.meta["trajectory_file"] == str(traj)
    assert stiff.rmse()[0] < soft.rmse()[0]          # stiffer PD tracks joint 1 better


def test_flexible_modes(tmp_path):
    f = _profile(tmp_path, "t,v1,v2\n0,2,2\n0.1,0,0\n")
    assert main(["simulate", "--voltages", str(f), "--preset", "flexible", "--modes", "2",
                 "--out", str(tmp_path / "flex")]) == 0
    meta = json.loads((tmp_path / "flex.json").read_text())
    assert meta["params"]["arm"]["EI2"] == 0.359 and meta["n_modes"] == 2


BAD_CASES = {
    "negative mass preset": (["--pd", "--preset", "{bad_toml}"],
                             "bad.toml: arm.m_e: expected a positive number [kg], got -0.13"),
    "bad toml syntax": (["--pd", "--preset", "{syntax_toml}"], "expected a valid TOML file"),
    "unknown preset": (["--pd", "--preset", "nope"], "preset: expected one of"),
    "nan voltage": (["--voltages", "{nan_csv}"], "row 2 column v1: expected a finite number"),
    "text voltage": (["--voltages", "{text_csv}"], "row 1 column v2: expected a number [V]"),
    "time not increasing": (["--voltages", "{back_csv}"],
                            "row 3 column t: expected a time greater than the previous row"),
    "missing column": (["--voltages", "{cols_csv}"], "header: expected columns t, v1, v2"),
    "one row": (["--voltages", "{one_csv}"], "expected at least 2 data rows"),
    "missing file": (["--voltages", "{missing}"], "expected an existing, readable CSV file"),
    "both modes": (["--voltages", "{good_csv}", "--pd"], "expected exactly one of"),
    "neither mode": ([], "expected exactly one of --voltages FILE or --pd, got neither"),
    "kp with voltages": (["--voltages", "{good_csv}", "--kp", "1", "1"],
                         "--kp: expected to be used with --pd only"),
    "negative kp": (["--pd", "--kp", "-1", "1"], "--kp: expected two finite numbers >= 0"),
    "bad dt": (["--voltages", "{good_csv}", "--dt", "0"], "--dt: expected a period"),
    "negative modes": (["--pd", "--modes", "-1"], "--modes"),
    "out is a folder": (["--pd", "--out", "{tmp}"], "--out: expected a file stem"),
    "out not writable": (["--voltages", "{good_csv}", "--out", "{good_csv}/run"],
                         "--out: expected a writable file stem"),
    "clamped-mass without tip": (["--pd", "--preset", "{cm_toml}", "--modes", "1"],
                                 "arm.tip_mass: expected > 0"),
}


@pytest.mark.parametrize("case", list(BAD_CASES))
def test_bad_input_exit_2_one_line_no_traceback(tmp_path, capsys, case):
    files = {
        "bad_toml": ('base = "paper"\n[arm]\nm_e = -0.13\n', "bad.toml"),
        "syntax_toml": ('base = "paper"\n[arm\n', "syntax.toml"),
        "cm_toml": ('base = "paper"\n[arm]\nmode_shape = "clamped-mass"\nn_modes = 0\n', "cm.toml"),
        "nan_csv": ("t,v1,v2\n0,0,0\n0.1,nan,0\n", "nan.csv"),
        "text_csv": ("t,v1,v2\n0,0,zero\n", "text.csv"),
        "back_csv": ("t,v1,v2\n0,0,0\n0.2,1,1\n0.1,0,0\n", "back.csv"),
        "cols_csv": ("time,v1,v2\n0,0,0\n0.1,0,0\n", "cols.csv"),
        "one_csv": ("t,v1,v2\n0,0,0\n", "one.csv"),
        "good_csv": ("t,v1,v2\n0,0,0\n0.1,1,1\n", "good.csv"),
    }
    subs = {"tmp": str(tmp_path), "missing": str(tmp_path / "missing.csv")}
    for key, (text, name) in files.items():
        (tmp_path / name).write_text(text)
        subs[key] = str(tmp_path / name)
    extra, message = BAD_CASES[case]
    args = ["simulate"] + [a.format(**subs) for a in extra]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "out" / "run")]
    capsys.readouterr()
    code = main(args)
    captured = capsys.readouterr()
    assert code == 2, captured
    err = captured.err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("viscoarm: error: ") and message in err, err
    assert "Traceback" not in captured.err + captured.out
    assert not (tmp_path / "out").exists()                       # nothing half-written


def test_blown_up_pd_run_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys):
    """The blow-up rule of viscoarm.simulate holds for viscoarm simulate too: extreme (if
    individually valid) friction makes the PD run's state blow up; one line naming --preset,
    exit 2, no OUT.csv / OUT.json (the runner alone would write a run of 1e15 rad errors)."""
    preset = tmp_path / "stiff.toml"
    preset.write_text('base = "paper"\n[equipment]\ncoulomb = [1e7, 1e7]\n'
                      'coulomb_velocity = 1e-9\n')
    out = tmp_path / "out" / "pd"
    capsys.readouterr()
    code = main(["simulate", "--pd", "--preset", str(preset), "--modes", "0", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "--preset" in err[0] and "blew up" in err[0], err
    assert not list(tmp_path.rglob("pd*"))


def test_pd_run_records_the_reference_engine(tmp_path):
    assert main(["simulate", "--pd", "--modes", "0", "--out", str(tmp_path / "pd")]) == 0
    meta = json.loads((tmp_path / "pd.json").read_text())
    assert meta["engine"] == "reference" and meta["mode"] == "pd"
