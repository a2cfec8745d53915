"""Safety supervisor: every check trips, zeroes the output in the same call, latches, records."""
import math

import numpy as np
import pytest

from viscoarm.equipment.protocol import STATUS_CURRENT_LIMIT, STATUS_DEVICE_FAULT, Reading
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.equipment.supervisor import SafetyLimits, SafetySupervisor
from viscoarm.equipment.protocol import STATUS_NOT_HOMED, STATUS_WATCHDOG
from viscoarm.equipment.udp import LinkTimeout
from viscoarm.errors import ParameterError, SafetyFault
from viscoarm.loop.reference import run_closed_loop
from viscoarm.trajectories import default_trajectory
from viscoarm.params import load_params
from simple_pd import PD

P = load_params("paper")
CPR = (4096, 4096)


class Scripted:
    """A fake device that returns scripted readings and records every command."""

    counts_per_rev = CPR

    def __init__(self, readings, events=None, fail_read_at=None):
        self.readings = [r if isinstance(r, Reading) else Reading(*r) for r in readings]
        self.i = 0
        self.writes = []
        self.events = events or {}
        self.fail_read_at = fail_read_at

    def reset(self, *, q0=None, seed=None):
        self.i = 0
        return self.readings[0]

    def read(self):
        self.i += 1
        if self.fail_read_at == self.i:
            raise LinkTimeout("device udp://127.0.0.1:1: no reply to request 0x03 seq 9")
        return self.readings[self.i]

    def write(self, volts):
        self.writes.append(np.array(volts, float))

    def wait_until(self, t):
        pass

    def pop_link_events(self):
        return self.events.pop(self.i, [])

    def close(self):
        pass


def at_rest(n, dt=0.01, counts=(400, 400)):
    return [(k * dt, np.array(counts)) for k in range(n)]


def test_nan_command_zeroes_at_once_latches_and_records():
    dev = Scripted(at_rest(5))
    sup = SafetySupervisor(dev)
    sup.reset()
    sup.read()
    sup.write([0.5, -0.5])
    with pytest.raises(SafetyFault) as err:
        sup.write([math.nan, 0.0])
    assert err.value.exit_code == 3 and "\n" not in str(err.value)
    assert np.array_equal(dev.writes[-1], [0.0, 0.0])           # zero in the same call
    f = sup.fault
    assert f.kind == "command" and "not finite" in f.reason and f.tick == 1 and f.zero_sent
    # latched: whatever the controller asks for, the device gets zero
    with pytest.raises(SafetyFault):
        sup.write([1.0, 1.0])
    assert np.array_equal(dev.writes[-1], [0.0, 0.0])
    with pytest.raises(SafetyFault):
        sup.read()
    with pytest.raises(SafetyFault, match="acknowledged"):
        sup.reset()
    sup.acknowledge()
    sup.reset()
    assert sup.fault is None


def test_voltage_limit_fault_or_clamp():
    dev = Scripted(at_rest(3))
    sup = SafetySupervisor(dev, SafetyLimits(v_max=(5.0, 2.0)))
    sup.reset()
    sup.write([4.9, -1.9])
    with pytest.raises(SafetyFault, match="joint 2 -2.1 V beyond"):
        sup.write([1.0, -2.1])
    dev = Scripted(at_rest(3))
    sup = SafetySupervisor(dev, SafetyLimits(v_max=(5.0, 2.0), voltage_policy="clamp"))
    sup.reset()
    sup.write([9.0, -3.0])
    assert np.array_equal(dev.writes[-1], [5.0, -2.0]) and sup.fault is None


def test_angle_limit():
    c_lim = int(2.6 / (2 * math.pi) * 4096) + 2             # just beyond q_max of joint 2
    dev = Scripted(at_rest(2) + [(0.02, np.array([400, c_lim]))])
    sup = SafetySupervisor(dev, SafetyLimits(qd_max=(1e3, 1e3)))
    sup.reset()
    sup.read()
    with pytest.raises(SafetyFault, match="angle of joint 2"):
        sup.read()
    assert sup.fault.kind == "angle" and sup.fault.tick == 2


def test_speed_limit_catches_an_encoder_glitch():
    # 10 rad/s over 10 ms at 4096 counts/rev is 65 counts; a 70-count jump must trip, 60 not
    dev = Scripted([(0.0, np.array([400, 400])), (0.01, np.array([460, 400])),
                    (0.02, np.array([530, 400]))])
    sup = SafetySupervisor(dev)
    sup.reset()
    sup.read()
    with pytest.raises(SafetyFault, match="speed of joint 1") as err:
        sup.read()
    assert "460 -> 530" in str(err.value) and sup.fault.kind == "speed"


@pytest.mark.parametrize("t2, kind, words", [(0.005, "out_of_order", "before the previous"),
                                             (0.01, "stale", "did not advance"),
                                             (0.05, "stale", "ms apart")])
def test_device_time_must_advance_steadily(t2, kind, words):
    dev = Scripted([(0.0, np.array([400, 400])), (0.01, np.array([400, 400])),
                    (t2, np.array([400, 400]))])
    sup = SafetySupervisor(dev)
    sup.reset()
    sup.read()
    with pytest.raises(SafetyFault, match=words):
        sup.read()
    assert sup.fault.kind == kind


def test_slow_reply_is_stale():
    dev = Scripted([Reading(0.0, np.array([400, 400]), 0, {"rtt": 1e-4}),
                    Reading(0.01, np.array([400, 400]), 0, {"rtt": 0.0045})])
    sup = SafetySupervisor(dev)
    sup.reset()
    with pytest.raises(SafetyFault, match="round trip 4.50 ms"):
        sup.read()


@pytest.mark.parametrize("status, kind", [(STATUS_DEVICE_FAULT, "device"),
                                          (STATUS_WATCHDOG, "device"),
                                          (STATUS_NOT_HOMED, "reading")])
def test_device_status_flags_fault_at_once(status, kind):
    dev = Scripted([(0.0, np.array([400, 400])), (0.01, np.array([400, 400]), status)])
    sup = SafetySupervisor(dev)
    sup.reset()
    with pytest.raises(SafetyFault):
        sup.read()
    assert sup.fault.kind == kind


def test_non_finite_reading():
    dev = Scripted([(0.0, np.array([400, 400])), (math.nan, np.array([400, 400]))])
    sup = SafetySupervisor(dev)
    sup.reset()
    with pytest.raises(SafetyFault, match="not finite"):
        sup.read()
    dev = Scripted([(0.0, np.array([400.0, math.inf]))])
    with pytest.raises(SafetyFault, match="not finite"):
        SafetySupervisor(dev).reset()


def test_saturation_needs_consecutive_readings():
    sat = STATUS_CURRENT_LIMIT
    rs = [(k * 0.01, np.array([400, 400]), sat if k not in (0, 5) else 0) for k in range(20)]
    sup = SafetySupervisor(Scripted(rs), SafetyLimits(saturation_ticks=10))
    sup.reset()
    for k in range(1, 15):                 # readings 1-4 saturated, 5 clear, 6-14 saturated: 9
        sup.read()
    with pytest.raises(SafetyFault, match="current limit for 10 readings"):
        sup.read()
    assert sup.fault.tick == 15


def test_freeze_heuristic_needs_a_large_command():
    lim = SafetyLimits(freeze_ticks=20, freeze_volts=1.0)
    sup = SafetySupervisor(Scripted(at_rest(70)), lim)
    sup.reset()
    for _ in range(40):                     # small command: unchanged counts are normal (rest)
        sup.write([0.9, -0.9])
        sup.read()
    for _ in range(19):
        sup.write([2.0, 0.0])
        sup.read()
    with pytest.raises(SafetyFault, match="freeze suspected on joint 1"):
        sup.write([2.0, 0.0])
        sup.read()
    assert sup.fault.kind == "freeze"


@pytest.mark.parametrize("event, kind, words", [
    (("duplicate", 5, "x"), "duplicate", "duplicated packet"),
    (("out_of_order", 4, "x"), "out_of_order", "out-of-order"),
    (("retransmit", 4, "no reply within 4.0 ms"), "link", "missing reply"),
    (("malformed", None, "reply: expected magic"), "link", "malformed"),
    (("unexpected", 77, "x"), "link", "unexpected")])
def test_link_events_fault(event, kind, words):
    dev = Scripted(at_rest(4), events={2: [event]})
    sup = SafetySupervisor(dev)
    sup.reset()
    sup.read()
    with pytest.raises(SafetyFault, match=words):
        sup.read()
    assert sup.fault.kind == kind and sup.fault.events == [event]
    assert np.array_equal(dev.writes[-1], [0.0, 0.0])


def test_reordering_reported_as_out_of_order_even_with_its_retransmission():
    ev = [("retransmit", 4, "no reply within 4.0 ms"), ("out_of_order", 4, "late")]
    sup = SafetySupervisor(Scripted(at_rest(4), events={1: ev}))
    sup.reset()
    with pytest.raises(SafetyFault, match="out-of-order"):
        sup.read()


def test_missing_reply_is_a_link_fault():
    dev = Scripted(at_rest(4), fail_read_at=2)
    sup = SafetySupervisor(dev)
    sup.reset()
    sup.read()
    with pytest.raises(SafetyFault, match="no reply"):
        sup.read()
    assert sup.fault.kind == "link" and np.array_equal(dev.writes[-1], [0.0, 0.0])


@pytest.mark.parametrize("kw, words", [({"v_max": (0, 1)}, "v_max"), ({"q_min": (4, 0)}, "q_min"),
                                       ({"qd_max": "x"}, "qd_max"), ({"max_gap": -1}, "max_gap"),
                                       ({"freeze_ticks": 0}, "freeze_ticks"),
                                       ({"voltage_policy": "ignore"}, "voltage_policy")])
def test_bad_limits(kw, words):
    with pytest.raises(ParameterError, match=words):
        SafetyLimits(**kw)


def test_limits_from_params():
    lim = SafetyLimits.from_params(P)
    assert lim.v_max == (10.0, 10.0) and lim.q_max == tuple(P.arm.q_max)
    assert lim.max_gap == pytest.approx(0.03)


def test_no_false_alarm_on_a_normal_run_and_same_numbers():
    """Supervised or not, a healthy run is untouched (the supervisor only observes)."""
    traj = default_trajectory(P)
    plain = run_closed_loop(SimulatedArm(P, seed=2), PD(traj), traj, seed=2)
    sup = SafetySupervisor(SimulatedArm(P, seed=2), SafetyLimits.from_params(P))
    supervised = run_closed_loop(sup, PD(traj), traj, seed=2)
    assert sup.fault is None and sup.tick == len(traj.t)
    assert np.array_equal(plain.q, supervised.q) and np.array_equal(plain.volts, supervised.volts)
