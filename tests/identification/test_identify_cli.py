"""``viscoarm identify`` end to end: a lockstep device-sim serving a hidden arm over UDP, the
logs it writes read back with ``--log``, a run CSV, the Monte Carlo configuration, and the
identified preset driving that device better than the paper preset."""
from __future__ import annotations

import json

import numpy as np
import pytest

import viscoarm as va
from viscoarm.cli.main import main
from viscoarm.control.system import DEFAULT_K
from viscoarm.equipment.device_server import DeviceServer
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.equipment.udp import UdpEquipment
from viscoarm.identification.regressor import VoltageModel
from viscoarm.loop.reference import run_closed_loop
from viscoarm.params import load_identified, load_params
from viscoarm.studies.identification import ExcitationController, excitation_trajectory, \
    voltage_budget

from identification_arms import P, hidden_arm


@pytest.fixture(autouse=True)
def _loopback_only(monkeypatch):
    monkeypatch.setenv("VISCOARM_LOOPBACK_ONLY", "1")


@pytest.fixture(scope="module")
def device():
    """device-sim (lockstep) serving the hidden heavy arm; the client is not told about it."""
    srv = DeviceServer(SimulatedArm(hidden_arm("heavy"), seed=1), clock="lockstep").start()
    try:
        yield srv
    finally:
        srv.stop()
        srv.close()


@pytest.fixture(scope="module")
def from_device(device, tmp_path_factory):
    folder = tmp_path_factory.mktemp("identify-device")
    out, mc = folder / "my_arm.toml", folder / "mc.toml"
    code = main(["identify", "--device", device.url, "--out", str(out), "--montecarlo", str(mc),
                 "--json"])
    return code, folder, out, mc


def test_identify_on_a_device_writes_a_preset_that_loads(from_device, capsys):
    code, folder, out, mc = from_device
    assert code == 0
    assert sorted(p.name for p in folder.iterdir()) == [
        "mc.toml", "my_arm.fit.ticks.jsonl", "my_arm.toml", "my_arm.validation.ticks.jsonl"]
    p = load_params(out)
    H = hidden_arm("heavy")
    err = np.abs(np.subtract(p.equipment.deadzone_right, H.equipment.deadzone_right))
    assert np.all(err <= 0.03)
    marked = load_identified(out)
    for key in ("arm.m_e", "arm.B1", "arm.B2", "equipment.coulomb", "equipment.deadzone_right",
                "equipment.deadzone_left", "equipment.servo_gain", "equipment.encoder_noise"):
        assert key in marked and np.all(np.asarray(marked[key]["std_error"]) >= 0), key
    assert "A1" in marked["voltage_level"] and marked["method"].startswith("viscoarm identify")
    assert any("not observable" in n for n in marked["notes"])      # the stiff paper link


def test_identify_from_the_logs_gives_the_same_preset(from_device, tmp_path, capsys):
    """Deterministic: the logs the device run wrote, given back with --log, give the same
    preset text."""
    _, folder, out, _ = from_device
    again = tmp_path / "again.toml"
    code = main(["identify", "--log", str(folder / "my_arm.fit.ticks.jsonl"),
                 "--log", str(folder / "my_arm.validation.ticks.jsonl"), "--out", str(again),
                 "--name", "my_arm", "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert again.read_text() == out.read_text()
    assert result["validation"]["nrmse"][0] <= 0.10 and result["validation"]["nrmse"][1] <= 0.10
    assert set(result["fields"]) >= {"arm.m_e", "equipment.deadzone_left"}


def test_the_identified_preset_beats_the_paper_preset_through_the_device(from_device, device):
    """--feedforward mechanical with the identified preset against the paper preset, both run
    through the bridge on the device serving the hidden arm (simulated time)."""
    _, _, out, _ = from_device
    traj = va.default_trajectory(P)
    rmse = {}
    for label, model in (("paper", P), ("identified", load_params(out))):
        dev = UdpEquipment(device.url, timeout=0.5, counts_per_rev=P.equipment.encoder_counts)
        try:
            ctrl = va.make_controller(model, traj, feedforward="mechanical", k=DEFAULT_K)
            rmse[label] = run_closed_loop(dev, ctrl, traj, seed=3).rmse()
        finally:
            dev.close()
    assert np.all(rmse["identified"] < rmse["paper"]), rmse


def test_the_montecarlo_config_runs(from_device, capsys):
    _, _, out, mc = from_device
    code = main(["montecarlo", "--n", "2", "--config", str(mc), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["n"] == 2 and summary["n_ok"] == 2


def test_identify_from_one_run_csv(tmp_path, capsys):
    """A run saved by Run.save (a user's own log): one file, split 2/3 fit, 1/3 validation."""
    H = hidden_arm("light")
    traj, ex = excitation_trajectory(P, seed=2)
    ctrl = ExcitationController(P, traj, ex.rest, voltage_budget(P))
    run = run_closed_loop(SimulatedArm(H, seed=4), ctrl, traj, seed=4)
    csv_path, _ = run.save(tmp_path / "my_run")
    out = tmp_path / "from_csv.toml"
    code = main(["identify", "--log", str(csv_path), "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "first 67 %" in text and "NRMSE" in text
    est, true = VoltageModel.from_params(load_params(out)), VoltageModel.from_params(H)
    assert np.all(np.abs(est.breaks - true.breaks) <= 0.03)


def test_a_fault_during_the_excitation_is_exit_3_with_the_log_kept_and_no_preset(tmp_path,
                                                                                 capfd):
    """device-sim with an encoder glitch during the fit excitation: the supervisor stops the
    run (outputs zero), ``identify`` exits 3 with one line, the tick log keeps what ran and the
    fault, and no preset is written."""
    from viscoarm.equipment.faults import parse_fault
    from viscoarm.loop.ticklog import read_ticklog
    srv = DeviceServer(SimulatedArm(hidden_arm("light"), seed=1), clock="lockstep",
                       faults=[parse_fault("glitch:800,at=3")]).start()
    try:
        code = main(["identify", "--device", srv.url, "--out", str(tmp_path / "my_arm.toml")])
    finally:
        srv.stop()
        srv.close()
    err = capfd.readouterr().err.strip().splitlines()
    assert code == 3 and len(err) == 1 and "safety fault" in err[0], err
    assert not (tmp_path / "my_arm.toml").exists()
    log = read_ticklog(tmp_path / "my_arm.fit.ticks.jsonl")
    assert log.faults and log.faults[0]["kind"] == "speed" and 250 < len(log.ticks) < 400
