"""``device-sim --reset hold`` (protocol version 3): RESET zeroes the outputs and clears faults
but leaves the arm where it is; the first RESET after start homes the counters at its q0."""
import numpy as np
import pytest

from devicearms import serve
from viscoarm.equipment import packets as pk
from viscoarm.equipment.device_server import DeviceServer
from viscoarm.equipment.protocol import angle_to_counts
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.equipment.udp import DeviceError, UdpEquipment
from viscoarm.errors import ParameterError
from viscoarm.params import load_params

P = load_params("paper")
Q0 = np.array([0.5236, 1.5708])


def _drive(dev, volts, t_end, dt=0.01):
    t = 0.0
    while t < t_end - 1e-12:
        dev.write(volts)
        t += dt
        dev.wait_until(t)
    dev.write(np.zeros(2))


def test_first_reset_homes_then_resets_leave_the_arm_where_it_is():
    with serve("heavy_elbow") as srv:
        dev = UdpEquipment(srv.url, timeout=0.5)
        assert dev.hold and not dev.homed                 # HELLO: CAP_HOLD, NOT_HOMED
        r0 = dev.reset(q0=Q0, seed=1)
        home = angle_to_counts(Q0, dev.counts_per_rev)
        assert np.all(np.abs(r0.counts - home) <= 2)      # homed (0.5-count encoder noise)
        _drive(dev, np.array([1.5, -1.0]), 0.3)           # the arm moves ...
        moved = dev.read().counts
        assert np.all(np.abs(moved - r0.counts) > 5)
        true = srv.equipment.x[:4].copy()                 # posture and velocity at the RESET
        r1 = dev.reset(q0=Q0, seed=2)                     # ... and RESET does not move it back
        assert r1.t == 0.0 and np.all(np.abs(r1.counts - moved) <= 2)
        assert np.array_equal(srv.equipment.x[:4], true)  # the state is kept, velocity too
        assert srv.commands[-1][1:] == (0.0, 0.0)         # outputs zero
        dev.release()                                     # RELEASE keeps the counters homed
        dev.close()
        again = UdpEquipment(srv.url, timeout=0.5)
        assert again.hold and again.homed
        r2 = again.reset(q0=(0.0, 0.5), seed=3)           # q0 of a later RESET is not used
        assert np.all(np.abs(r2.counts - moved) <= 60)     # (it coasted a little)
        again.close()


def test_teleport_mode_is_the_simulation_convenience():
    with serve("heavy_elbow", reset="teleport") as srv:
        dev = UdpEquipment(srv.url, timeout=0.5)
        assert not dev.hold
        dev.reset(q0=Q0, seed=1)
        _drive(dev, np.array([1.5, -1.0]), 0.3)
        r = dev.reset(q0=Q0, seed=1)
        assert np.all(np.abs(r.counts - angle_to_counts(Q0, dev.counts_per_rev)) <= 2)
        dev.close()


def test_hold_reset_checks_q0_and_clears_a_latched_watchdog():
    with serve("heavy_elbow", watchdog=0.05) as srv:
        dev = UdpEquipment(srv.url, timeout=0.5)
        dev.reset(q0=Q0)
        with pytest.raises(DeviceError, match="bad value"):
            dev.reset(q0=(0.0, 3.0))                      # outside the joint limits
        dev.reset(q0=Q0)
        dev.write(np.array([0.5, 0.5]))
        dev.wait_until(0.2)                               # no WRITE for 0.2 s: watchdog
        assert dev.read().status & pk.STATUS_WATCHDOG
        assert not dev.reset(q0=Q0).status & pk.STATUS_WATCHDOG
        dev.close()


def test_hold_needs_an_equipment_that_can_rearm():
    class NoRearm:
        counts_per_rev = (16384, 4096)

        def reset(self, *, q0=None, seed=None):
            return SimulatedArm(P).reset(q0=q0)

        def wait_until(self, t):
            pass

    with pytest.raises(ParameterError, match="rearm"):
        DeviceServer(NoRearm(), reset="hold")
    with pytest.raises(ParameterError, match="reset"):
        DeviceServer(SimulatedArm(P), reset="bogus")


def test_device_sim_cli_refuses_a_bad_reset_mode(capsys):
    from viscoarm.cli.main import main
    assert main(["device-sim", "--port", "0", "--reset", "bogus"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--reset" in err[0]
