"""``viscoarm run``: simulated JSON output, and the real-time path against a served device
ending on an injected fault with exit code 3, one error line, and the tick log kept."""
import json

from viscoarm.cli.main import main
from viscoarm.equipment.device_server import DeviceServer
from viscoarm.equipment.faults import parse_fault
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.loop.ticklog import read_ticklog
from viscoarm.params import load_params


def test_run_json_has_rmse(capsys):
    assert main(["run", "--feedforward", "mechanical", "--modes", "0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["rmse"]) == 2 and all(0 < r < 0.05 for r in out["rmse"])


def test_realtime_run_fault_exits_3_and_keeps_the_log(tmp_path, capsys):
    """The real-time path's logic (pre-flight, supervisor, log, exit code) against a lockstep
    device: the loop runs in the device's simulated time, so the outcome does not depend on how
    loaded the machine is (the in-process device shares this interpreter)."""
    p = load_params("paper")
    srv = DeviceServer(SimulatedArm(p.replace(**{"arm.n_modes": 0}), seed=1), clock="lockstep",
                       faults=[parse_fault("glitch:2000,at=0.3")]).start()
    try:
        log = tmp_path / "rt.ticks.jsonl"
        code = main(["run", "--realtime", "--device", srv.url, "--log", str(log),
                     "--out", str(tmp_path / "rt")])
    finally:
        srv.stop()
        srv.close()
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert code == 3
    assert len(err) == 1 and err[0].startswith("viscoarm: error: safety fault (speed) at tick 30")
    assert "pre-flight" in cap.out and "lockstep device" in cap.out
    data = read_ticklog(log)
    assert data.faults and [t["k"] for t in data.ticks] == list(range(30))   # every tick to 0.3 s
    assert data.meta["preflight"]["lockstep"] is True and data.meta["preflight"]["n"] == 256
    assert json.loads((tmp_path / "rt.json").read_text())["faults"][0]["kind"] == "speed"


def test_realtime_log_is_never_replaced(tmp_path, capsys, monkeypatch):
    """An existing --log is refused before the device is touched; the default log name is
    numbered when taken, and said."""
    p = load_params("paper")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "run.ticks.jsonl").write_text("an earlier run's log\n")
    srv = DeviceServer(SimulatedArm(p.replace(**{"arm.n_modes": 0}), seed=1),
                       clock="lockstep").start()
    try:
        code = main(["run", "--realtime", "--device", srv.url, "--log", "run.ticks.jsonl"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and "never replaced" in err[0]
        assert srv.stats["requests"] == 0                        # nothing reached the device
        code = main(["run", "--realtime", "--device", srv.url, "--json"])
        out = json.loads(capsys.readouterr().out)
    finally:
        srv.stop()
        srv.close()
    assert code == 0 and out["log"] == "run-2.ticks.jsonl"
    assert (tmp_path / "run.ticks.jsonl").read_text() == "an earlier run's log\n"
    assert read_ticklog(tmp_path / "run-2.ticks.jsonl").complete


def test_json_output_is_strict(capsys):
    from viscoarm.cli.common import echo_json
    echo_json({"a": float("nan"), "b": [1.0, float("inf")], "c": (2, 3)})
    assert json.loads(capsys.readouterr().out) == {"a": None, "b": [1.0, None], "c": [2, 3]}


def test_run_ros2_integrator_close_to_the_reference(capsys):
    """--integrator ros2 runs the fused loop on the flexible arm; its RMSE is the reference
    path's within the count-level spread of single runs (distributions: benchmark 1)."""
    res = {}
    for integ in ("rk4", "ros2"):
        assert main(["run", "--feedforward", "mechanical", "--integrator", integ, "--json"]) == 0
        res[integ] = json.loads(capsys.readouterr().out)
    assert res["ros2"]["integrator"] == "ros2" and res["rk4"]["integrator"] == "rk4"
    for a, b in zip(res["ros2"]["rmse"], res["rk4"]["rmse"]):
        assert abs(a - b) < 0.1 * b
    assert main(["run", "--integrator", "ros2", "--realtime", "--device",
                 "udp://127.0.0.1:9"]) == 2
    assert "--integrator" in capsys.readouterr().err


def test_run_exp4_integrator_matches_the_reference(capsys):
    """--integrator exp4 runs the fused loop with the exponential integrator; at the reference's
    accuracy (1e-8 rad against an encoder count of 4e-4) the run's RMSE is RK4's to 1 %."""
    res = {}
    for integ in ("rk4", "exp4"):
        assert main(["run", "--feedforward", "mechanical", "--integrator", integ, "--json"]) == 0
        res[integ] = json.loads(capsys.readouterr().out)
    assert res["exp4"]["integrator"] == "exp4"
    for a, b in zip(res["exp4"]["rmse"], res["rk4"]["rmse"]):
        assert abs(a - b) < 0.01 * b


def test_run_follows_the_preset_integrator_and_records_it(tmp_path, capsys):
    """A preset with equipment.integrator = "ros2" runs ROS2 without the flag; --integrator rk4
    overrides it, and the written run's parameters name the integrator that ran."""
    preset = tmp_path / "fast.toml"
    preset.write_text('base = "paper"\n[equipment]\nintegrator = "ros2"\n')
    out = {}
    for extra, name in (([], "a"), (["--integrator", "rk4"], "b")):
        assert main(["run", "--preset", str(preset), "--feedforward", "mechanical", "--json",
                     "--out", str(tmp_path / name), *extra]) == 0
        out[name] = json.loads(capsys.readouterr().out)
        rec = json.loads((tmp_path / f"{name}.json").read_text())
        assert rec["integrator"] == out[name]["integrator"]
    assert out["a"]["integrator"] == "ros2" and out["b"]["integrator"] == "rk4"


def test_run_blown_up_simulation_is_one_line_exit_2(tmp_path, capsys):
    """Extreme (individually valid) friction makes the simulated state blow up: every path
    says so in one line naming --preset, exit 2, and writes nothing."""
    preset = tmp_path / "stiff.toml"
    preset.write_text('base = "paper"\n[equipment]\ncoulomb = [1e7, 1e7]\n'
                      'coulomb_velocity = 1e-9\n')
    for extra in (["--modes", "0"], [], ["--integrator", "ros2"]):
        out = tmp_path / "r"
        code = main(["run", "--preset", str(preset), "--out", str(out), *extra])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2, extra
        assert len(err) == 1 and "--preset" in err[0] and "blew up" in err[0], err
        assert not list(tmp_path.glob("r.*"))
