"""check_equipment on every backend of the I/O protocol, and on devices built to break it."""
import math

import numpy as np
import pytest

from viscoarm.equipment.conformance import EquipmentNonConformance, check_equipment
from viscoarm.equipment.device_server import DeviceServer
from viscoarm.equipment.faults import FaultyEquipment
from viscoarm.equipment.nominal_plant import NominalPlantEquipment
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.equipment.supervisor import SafetySupervisor
from viscoarm.equipment.udp import UdpEquipment
from viscoarm.params import load_params

P = load_params("paper")
RIGID = P.replace(**{"arm.n_modes": 0})


def passed(report):
    return {c.name for c in report.checks if c.outcome == "pass"}


@pytest.mark.parametrize("integrator", ["rk4", "ros2", "exp4"])
@pytest.mark.parametrize("backend", ["compiled", "reference"])
@pytest.mark.parametrize("arm", ["rigid", "flexible"])
def test_simulated_arm_conforms(integrator, backend, arm):
    params = RIGID if arm == "rigid" else P.replace(**{"arm.EI2": 0.359})
    if backend == "reference" and arm == "flexible" and integrator == "exp4":
        params = params.replace(**{"equipment.exp_tolerance": 1e-4})    # the protocol, not the
        # accuracy, is checked here; the numpy EXP4 (scipy expm per flow) takes ~0.1 s a tick
    if backend == "reference" and arm == "flexible" and integrator == "rk4":
        params = params.replace(**{"arm.n_modes": 1})       # the numpy RK4 at 430 substeps a
    dev = SimulatedArm(params, seed=0, backend=backend, integrator=integrator)   # tick is slow
    rep = check_equipment(dev)
    assert rep.ok and len(passed(rep)) == 11, str(rep)


def test_nominal_plant_conforms():
    rep = check_equipment(NominalPlantEquipment(RIGID))
    assert rep.ok and "close" in passed(rep) and "refuses-nan" in passed(rep), str(rep)


def test_mujoco_arm_conforms():
    pytest.importorskip("mujoco")           # an optional third-party backend
    from viscoarm.equipment.mujoco_backend import MujocoArm
    rep = check_equipment(MujocoArm(RIGID, seed=0))
    assert rep.ok and len(passed(rep)) == 11, str(rep)


def test_fault_injection_wrapper_without_faults_conforms():
    rep = check_equipment(FaultyEquipment(SimulatedArm(RIGID, seed=0), []))
    assert rep.ok and len(passed(rep)) == 11, str(rep)


def test_supervised_device_conforms():
    """The supervisor refuses NaN and 1000 V itself (a latched fault, cleared between checks)."""
    arm = SimulatedArm(RIGID, seed=0)
    rep = check_equipment(SafetySupervisor(arm), output=lambda: arm.tau_m)
    assert rep.ok and len(passed(rep)) == 11, str(rep)
    assert "refused (SafetyFault)" in {c.detail for c in rep.checks}


def test_udp_client_against_device_sim_conforms(monkeypatch):
    monkeypatch.setenv("VISCOARM_LOOPBACK_ONLY", "1")
    arm = SimulatedArm(RIGID, seed=0)
    srv = DeviceServer(arm, clock="lockstep").start()
    try:
        dev = UdpEquipment(srv.url, timeout=0.5)
        rep = check_equipment(dev, output=lambda: srv.equipment.tau_m)
    finally:
        srv.stop()
        srv.close()
    assert rep.ok and len(passed(rep)) == 11, str(rep)


# --------------------------------------------------------------------- devices that break it
class _Broken(SimulatedArm):
    pass


class ClockStuck(_Broken):
    def wait_until(self, t):                 # never lets time run
        pass


class NanDrives(_Broken):
    def write(self, volts):                  # NaN becomes full scale, silently
        v = np.nan_to_num(np.asarray(volts, float), nan=10.0)
        super().write(v)
        self.status = 0


class KeepsDriving(_Broken):
    def close(self):                         # leaves the last command on
        pass


class FloatCounts(_Broken):
    def read(self):
        r = super().read()
        r.counts = r.counts.astype(float)
        return r


class NoiseUnseeded(_Broken):
    def reset(self, *, q0=None, seed=None):
        return super().reset(q0=q0, seed=np.random.randint(1 << 30))


@pytest.mark.parametrize("cls, failing", [(ClockStuck, {"time", "responds"}),
                                          (NanDrives, {"refuses-nan"}),
                                          (KeepsDriving, {"close"}),
                                          (FloatCounts, {"reset", "hold-at-rest"}),
                                          (NoiseUnseeded, {"determinism"})])
def test_checker_finds_each_broken_device(cls, failing):
    params = RIGID.replace(**{"equipment.encoder_noise": [2.0, 2.0]})   # noise that shows
    dev = cls(params, seed=0)
    with pytest.raises(EquipmentNonConformance, match=sorted(failing)[0]):
        check_equipment(dev)
    rep = check_equipment(cls(params, seed=0), strict=False, tolerance_counts=8)
    assert failing <= {c.name for c in rep.failures}, str(rep)


def test_report_prints_every_check():
    rep = check_equipment(SimulatedArm(RIGID, seed=0))
    text = str(rep)
    assert text.startswith("check_equipment(SimulatedArm): conforms")
    assert len(text.splitlines()) == 12 and all(math.isfinite(len(c.detail)) for c in rep.checks)
