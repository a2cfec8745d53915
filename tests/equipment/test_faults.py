"""Fault injection: every fault ends in zero voltage within one tick of its detection, with the
fault latched, recorded, and the log holding every tick up to it."""
import math

import numpy as np
import pytest

from viscoarm.equipment.device_server import DeviceServer
from viscoarm.equipment.faults import FaultSpec, FaultyEquipment, TransportFaults, parse_fault
from viscoarm.equipment.protocol import STATUS_CURRENT_LIMIT
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.equipment.supervisor import SafetyLimits
from viscoarm.equipment.udp import UdpEquipment
from viscoarm.errors import ParameterError
from viscoarm.loop.realtime import run_realtime
from viscoarm.loop.ticklog import read_ticklog
from viscoarm.trajectories import Q_START, reach
from viscoarm.params import load_params
from simple_pd import PD

P = load_params("paper")
DT = P.sample_time
SimulatedArm(P).wait_until(1e-3)     # load the compiled integrator before any timed run


@pytest.fixture(autouse=True)
def _loopback_only(monkeypatch):
    monkeypatch.setenv("VISCOARM_LOOPBACK_ONLY", "1")


TRAJ = reach(P, Q_START, (0.06, 0.06), 1.0, t_hold_before=0.1, t_hold_after=0.1)


def run_with(tmp_path, faults, *, clock="lockstep", latency=0.1, timeout=0.1, traj=TRAJ):
    """Real-time run of the PD controller on a served simulated arm with ``faults``.

    The latency and timeout limits are relaxed where a test is not about them (client and
    server share one Python process and its GIL here), and deadline misses only hold (the
    machine is shared; the miss policy is tested in tests/experiments/test_realtime.py)."""
    srv = DeviceServer(SimulatedArm(P, seed=5), clock=clock, faults=faults).start()
    dev = UdpEquipment(srv.url, timeout=timeout, slow_timeout=0.5)
    log = tmp_path / "run.jsonl"
    try:
        run = run_realtime(dev, PD(traj), traj, log=log, params=P, seed=5, miss_policy="hold",
                           limits=SafetyLimits.from_params(P, max_latency=latency))
    finally:
        dev._sock.close()            # no zero-on-close: the test looks at what the run left
        srv.stop()
    return run, srv, read_ticklog(log)


def check_fault_handling(run, srv, log, kind):
    """The common guarantees: latched fault of ``kind``, exit code 3, zero voltage applied to
    the device no later than one tick after detection, every tick before it in the log."""
    assert run.meta["exit_code"] == 3 and len(run.faults) == 1
    f = run.faults[0]
    assert f["kind"] == kind, f
    k = f["tick"]
    n_done = k + 1 if f["phase"] == "wait" else k          # tick k complete if after its write
    assert [t["k"] for t in log.ticks] == list(range(n_done))        # all ticks up to the fault
    assert log.faults == [{"type": "fault", **f}] and log.end["status"] == "fault"
    assert len(run.t) == n_done and np.array_equal(log.column("volts"), run.volts)
    t_detect = n_done * DT                                  # device time at detection
    after = [c for c in srv.commands if c[0] >= t_detect - 1e-9]
    assert after and after[0][0] <= t_detect + DT + 1e-9, (t_detect, after[:2])
    assert all(c[1:] == (0.0, 0.0) for c in after)                    # zero, and stays zero
    nonzero_before = [c for c in srv.commands if c[0] < t_detect and c[1:] != (0.0, 0.0)]
    assert nonzero_before                                             # it was driving before
    return f, n_done


def test_packet_loss_once_is_a_missing_reply(tmp_path):
    run, srv, log = run_with(tmp_path, ["loss:1,at=0.3,n=1"])        # one request lost
    f, n_done = check_fault_handling(run, srv, log, "link")
    assert "missing reply" in f["reason"] and f["zero_sent"]
    assert n_done == 30 and srv.transport.counts["loss"] == 1


def test_dead_link_the_device_watchdog_zeroes_the_outputs(tmp_path):
    """Everything lost from 0.3 s: the host cannot command zero, the device watchdog does."""
    run, srv, log = run_with(tmp_path, ["loss:1,at=0.3"], clock="wall")
    f = run.faults[0]
    assert f["kind"] == "link" and "no reply" in f["reason"] and not f["zero_sent"]
    assert [t["k"] for t in log.ticks] == list(range(f["tick"] + (f["phase"] == "wait")))
    cmds = list(srv.commands)
    i_last = max(i for i, c in enumerate(cmds) if c[1:] != (0.0, 0.0))
    t_zero, v1, v2 = cmds[i_last + 1]                     # what came next: the watchdog's zero
    assert (v1, v2) == (0.0, 0.0) and t_zero == pytest.approx(cmds[i_last][0] + srv.watchdog,
                                                              abs=1e-9)
    assert srv.stats["watchdog_trips"] == 1


def test_delay_is_a_stale_reply(tmp_path):
    run, srv, log = run_with(tmp_path, ["delay:150,at=0.3"], latency=0.1, timeout=0.4)
    f, n_done = check_fault_handling(run, srv, log, "stale")
    assert "round trip" in f["reason"] and n_done == 30


def test_duplicated_reply(tmp_path):
    run, srv, log = run_with(tmp_path, ["duplicate:1,at=0.3"])
    f, n_done = check_fault_handling(run, srv, log, "duplicate")
    assert "received twice" in f["reason"] and n_done == 30


def test_reordered_reply(tmp_path):
    run, srv, log = run_with(tmp_path, ["reorder:at=0.3"])
    f, n_done = check_fault_handling(run, srv, log, "out_of_order")
    assert "out-of-order" in f["reason"] and n_done == 30
    assert [e[0] for e in f["events"]] == ["retransmit", "out_of_order"]


def test_encoder_glitch_is_a_speed_fault(tmp_path):
    run, srv, log = run_with(tmp_path, ["glitch:300,joint=1,at=0.3"])
    f, n_done = check_fault_handling(run, srv, log, "speed")
    assert "speed of joint 1" in f["reason"] and n_done == 30


def test_sensor_freeze(tmp_path):
    run, srv, log = run_with(tmp_path, ["freeze:joint=1,at=0.3"])
    f, _ = check_fault_handling(run, srv, log, "freeze")
    assert "freeze suspected" in f["reason"]
    # counts never changed from the freeze to the detection, while the command grew beyond 1 V
    assert "joint 1" in f["reason"]
    c = log.column("counts")[:, 0]
    assert np.all(c[30:] == c[30]) and np.any(c[:30] != c[30])
    assert np.all(np.abs(log.column("volts")[-10:, 0]) >= 1.0)


def test_motor_driver_saturation(tmp_path):
    run, srv, log = run_with(tmp_path, ["saturate:0.3,at=0.3"])
    f, _ = check_fault_handling(run, srv, log, "saturation")
    assert "current limit for 10 readings" in f["reason"]
    status = log.column("status").astype(int)
    assert np.all(status[-9:] & STATUS_CURRENT_LIMIT)               # 9 logged + the 10th tripped


def test_healthy_run_for_comparison(tmp_path):
    run, srv, log = run_with(tmp_path, [])
    assert run.faults == [] and run.meta["exit_code"] == 0 and log.end["status"] == "ok"
    assert len(log.ticks) == len(TRAJ.t) and srv.commands[-1][1:] == (0.0, 0.0)


# ---- the pieces ---------------------------------------------------------------------------

def test_parse_fault_values_and_defaults():
    assert parse_fault("loss") == FaultSpec("loss", value=1.0)
    assert parse_fault("loss:0.25,at=1,for=2") == FaultSpec("loss", at=1.0, duration=2.0,
                                                           value=0.25)
    assert parse_fault("DELAY:6") == FaultSpec("delay", value=6.0)
    assert parse_fault("glitch:-800,joint=2") == FaultSpec("glitch", value=-800, joint=2)
    assert parse_fault("glitch").joint == 1 and parse_fault("freeze").joint == 0
    assert parse_fault("duplicate:2,n=3") == FaultSpec("duplicate", n=3, value=2)
    assert parse_fault("loss:n=2") == FaultSpec("loss", n=2, value=1.0)
    assert parse_fault("reorder:at=0.1") == FaultSpec("reorder", at=0.1)


@pytest.mark.parametrize("spec, words", [("", "KIND"), ("explode", "kind"), ("loss:0", "p"),
                                         ("loss:1.5", "p"), ("delay:-1", "ms"), ("delay:x", "ms"),
                                         ("glitch:0", "non-zero"), ("glitch:1.5", "integer"),
                                         ("freeze:3", "key=value"), ("freeze:joint=3", "joint"),
                                         ("loss:joint=1", "key among"), ("loss:at=-1", "at"),
                                         ("loss:at=nan", "at"), ("duplicate:0", "copies"),
                                         ("reorder:n=0", "n"), (None, "KIND")])
def test_parse_fault_errors_are_one_line(spec, words):
    with pytest.raises(ParameterError, match=words) as err:
        parse_fault(spec)
    assert "\n" not in str(err.value)


def test_transport_faults_plan():
    tf = TransportFaults([parse_fault("duplicate:2,at=1,n=1"), parse_fault("reorder:at=2")])
    assert tf.plan(b"a", 0.5) == [(0.0, b"a")]
    assert tf.plan(b"b", 1.0) == [(0.0, b"b")] * 3                    # 1 + 2 copies, once
    assert tf.plan(b"c", 1.5) == [(0.0, b"c")]
    assert tf.plan(b"d", 2.0) == []                                   # held back
    assert tf.plan(b"e", 2.01) == [(0.0, b"d"), (0.0, b"e")]          # released with the next
    tf = TransportFaults([parse_fault("loss:0.5,at=0,for=1")], seed=1)
    lost = [tf.lose(0.5) for _ in range(2000)]
    assert 900 < sum(lost) < 1100 and not any(tf.lose(1.5) for _ in range(100))
    assert TransportFaults([parse_fault("delay:4,for=1")]).plan(b"x", 0.6) == [(0.004, b"x")]


def test_faulty_equipment_in_process():
    arm = FaultyEquipment(SimulatedArm(P, seed=1),
                          ["saturate:0.5,joint=2,at=0", "glitch:7,at=0.02"])
    arm.reset(q0=(0.5, 1.5))
    c0 = arm.read().counts
    arm.write([2.0, -2.0])
    assert np.array_equal(arm.applied, [2.0, -0.5]) and arm.read().status & STATUS_CURRENT_LIMIT
    arm.wait_until(0.02)
    c1 = arm.read().counts
    assert c1[0] - c0[0] >= 7                                         # the glitch offset
    with pytest.raises(ParameterError, match="transport"):
        FaultyEquipment(SimulatedArm(P), ["loss"])
    assert math.isclose(arm.inner.volts[1], -0.5)
