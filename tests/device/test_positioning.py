"""The supervised move to a run's start posture on an arm that stays where RESET finds it."""
import numpy as np
import pytest

from devicearms import serve
from viscoarm.equipment.protocol import counts_to_angle
from viscoarm.equipment.supervisor import SafetySupervisor
from viscoarm.equipment.udp import UdpEquipment
from viscoarm.errors import ParameterError, SafetyFault
from viscoarm.loop.positioning import MoveSettings, PositionedDevice, minimum_jerk_move, move_to
from viscoarm.params import load_params

P = load_params("paper")
START = np.array([0.5236, 1.5708])


def test_planned_move_is_minimum_jerk_within_the_speed_bound():
    s = MoveSettings(speed=0.5)
    q, qd, qdd = minimum_jerk_move((0.2, 1.0), (0.7, 1.6), 0.01, s)
    assert np.allclose(q[0], (0.2, 1.0)) and np.allclose(q[-1], (0.7, 1.6))
    assert np.allclose(qd[[0, -1]], 0) and np.allclose(qdd[[0, -1]], 0)
    assert np.max(np.abs(qd)) <= 0.5 + 1e-9                   # the bound, reached by joint 2
    assert np.max(np.abs(qd[:, 1])) == pytest.approx(0.5, rel=2e-3)
    # velocity is the derivative of the position (central differences)
    assert np.allclose(np.gradient(q, 0.01, axis=0)[1:-1], qd[1:-1], atol=2e-4)
    q, _, _ = minimum_jerk_move(START, START, 0.01, s)           # no distance: min duration
    assert len(q) == 51 and np.allclose(q, START)


@pytest.mark.parametrize("start", [(0.73, 0.92), (0.2, 1.9), (0.9, 1.2)])
def test_move_settles_at_the_start_posture_bounded_in_speed_and_voltage(start):
    s = MoveSettings()
    with serve("heavy_elbow") as srv:
        dev = UdpEquipment(srv.url, timeout=0.5)
        dev.reset(q0=start, seed=0)                    # homes the counters: the arm is there
        sup = SafetySupervisor(dev, s.limits(P))        # speed limit 2 rad/s, voltage 3 V
        rec = move_to(sup, P, START, seed=1, settings=s)
        assert rec.settled_s is not None and rec.settled_s <= rec.planned_s + s.timeout
        assert np.allclose(rec.start, start, atol=2e-3)
        assert np.all(np.abs(rec.error_counts) <= s.tolerance)
        q_true = srv.equipment.x[:2]
        lsb = 2 * np.pi / np.asarray(dev.counts_per_rev, float)
        assert np.all(np.abs(q_true - START) <= 3 * lsb)          # truly there, not just read
        assert np.all(np.abs(srv.equipment.x[srv.equipment.dof:][:2]) < 0.05)   # at rest
        volts = np.array([c[1:] for c in srv.commands])
        assert np.max(np.abs(volts)) <= s.volts + 1e-9
        assert srv.commands[-1][1:] == (0.0, 0.0)                 # outputs zero at the end
        assert sup.fault is None
        dev.close()


def test_a_move_that_does_not_settle_is_a_fault_with_the_outputs_zero():
    s = MoveSettings(tolerance=(0.01, 0.01), timeout=0.4)     # tighter than the encoder noise
    with serve("heavy_elbow") as srv:
        dev = UdpEquipment(srv.url, timeout=0.5)
        dev.reset(q0=(0.73, 0.92), seed=0)
        sup = SafetySupervisor(dev, s.limits(P))
        with pytest.raises(SafetyFault, match="did not settle"):
            move_to(sup, P, START, seed=1, settings=s)
        assert sup.fault.kind == "move" and sup.fault.zero_sent
        assert srv.commands[-1][1:] == (0.0, 0.0)
        dev.close()


def test_positioned_device_moves_only_an_arm_that_holds():
    with serve("heavy_elbow", reset="teleport") as srv:
        dev = PositionedDevice(UdpEquipment(srv.url, timeout=0.5), P)
        for q0 in ((0.73, 0.92), START):
            r = dev.reset(q0=q0, seed=0)
            assert np.allclose(counts_to_angle(r.counts, dev.counts_per_rev), q0, atol=3e-3)
        assert dev.moves == []
        dev.close()
    with serve("heavy_elbow") as srv:
        dev = PositionedDevice(UdpEquipment(srv.url, timeout=0.5), P)
        r = dev.reset(q0=(0.73, 0.92), seed=0)             # homes there: no move
        assert dev.homed_here and dev.moves == []
        r = dev.reset(q0=START, seed=5)                    # then moves, and restarts the session
        assert len(dev.moves) == 1 and r.t == 0.0
        assert np.allclose(counts_to_angle(r.counts, dev.counts_per_rev), START, atol=4e-3)
        dev.close()


@pytest.mark.parametrize("kw,words", [({"speed": 0}, "speed"), ({"volts": -1}, "volts"),
                                      ({"tolerance": (1,)}, "tolerance"),
                                      ({"settle_ticks": 2}, "settle_ticks"),
                                      ({"timeout": float("nan")}, "timeout")])
def test_move_settings_are_checked(kw, words):
    with pytest.raises(ParameterError, match=words):
        MoveSettings(**kw)
