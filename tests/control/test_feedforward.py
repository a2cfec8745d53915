"""Feedforward members: none and the mechanical model (inverse dynamics in volts)."""
import numpy as np
import pytest

from viscoarm.control.feedback import torque_to_volts
from viscoarm.control.feedforward import MechanicalFeedforward, NoFeedforward
from viscoarm.control.lipschitz import simulate_rigid_zoh
from viscoarm.dynamics import nominal_model
from viscoarm.dynamics.rigid import inverse_dynamics
from viscoarm.equipment.nominal_plant import NominalPlantEquipment
from viscoarm.equipment.protocol import counts_to_angle
from viscoarm.errors import ParameterError
from viscoarm.trajectories import Q_START, default_trajectory, reach
from viscoarm.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params("paper")


def test_none(params):
    tr = default_trajectory(params)
    ff = NoFeedforward()
    assert ff.name == "none"
    assert ff.plan(tr).shape == (tr.n_steps, 2) and not ff.plan(tr).any()
    assert not ff.voltage(tr.q[0], tr.qd[0], tr.qdd[0]).any()


def test_mechanical_plan_equals_per_tick(params):
    tr = default_trajectory(params)
    ff = MechanicalFeedforward(params)
    plan = ff.plan(tr)
    ticks = np.array([ff.voltage(tr.q[k], tr.qd[k], tr.qdd[k]) for k in range(tr.n_steps)])
    np.testing.assert_allclose(plan, ticks, rtol=1e-13, atol=1e-15)
    tau = inverse_dynamics(tr.q, tr.qd, tr.qdd, params) + [params.arm.B1, params.arm.B2] * tr.qd
    np.testing.assert_allclose(plan, torque_to_volts(tau, params), rtol=1e-13)
    # the default reach needs well under a volt (0.16 V shoulder: inside the +-0.2 V dead zone)
    np.testing.assert_allclose(np.abs(plan).max(0), [0.1616, 0.7123], atol=5e-4)


def _zoh_error(params, ff, dt, simulate):
    tr = reach(params, Q_START, (0.06, 0.06), 1.5, t_hold_before=0.1, t_hold_after=0.1, dt=dt)
    # sample the torque mid-interval so the zero-order hold is second-order accurate
    mid = reach(params, Q_START, (0.06, 0.06), 1.5, t_hold_before=0.1 - dt / 2,
                t_hold_after=0.1 + dt / 2, dt=dt)
    volts = ff.plan(mid)[: tr.n_steps]
    q = simulate(volts, tr, dt)
    return np.abs(q - tr.q).max()


def test_mechanical_drives_rigid_model_along_reference(params):
    """Open loop: the inverse-dynamics volts, applied to the rigid arm (+ B), reproduce the
    reference; the error shrinks with dt like a second-order hold error (independent check
    of inverse dynamics against forward integration)."""
    ff = MechanicalFeedforward(params)
    gain = np.asarray(params.equipment.Kt) * np.asarray(params.equipment.servo_gain)

    def sim(volts, tr, dt):
        return simulate_rigid_zoh(params, volts * gain, tr.q[0], dt=dt, n_sub=2)

    e1 = _zoh_error(params, ff, 0.01, sim)
    e2 = _zoh_error(params, ff, 0.005, sim)
    assert e1 < 2e-5
    assert e2 < e1 / 3                                   # ~ dt^2 convergence


def test_nominal_model_member_on_nominal_plant(params):
    nm = nominal_model(params)
    ff = MechanicalFeedforward(params, nominal=nm)
    tr = default_trajectory(params)
    np.testing.assert_allclose(ff.plan(tr), torque_to_volts(nm.torque(tr.qd, tr.qdd), params))

    def sim(volts, tr, dt):
        dev = NominalPlantEquipment(params.replace(sample_time=dt))
        dev.reset(q0=tr.q[0])
        q = []
        for k, v in enumerate(volts):
            q.append(counts_to_angle(dev.read().counts, dev.counts_per_rev))
            dev.write(v)
            dev.wait_until((k + 1) * dt)
        return np.array(q)

    e1 = _zoh_error(params, ff, 0.01, sim)
    assert e1 < 2e-5
    assert _zoh_error(params, ff, 0.005, sim) < e1 / 3


def test_other_params_model_and_bad_nominal(params):
    heavy = params.replace(**{"arm.m_e": 0.2})
    tr = default_trajectory(params)
    a = MechanicalFeedforward(params).plan(tr)
    b = MechanicalFeedforward(params, nominal=heavy).plan(tr)
    assert np.abs(b[:, 0]).max() > np.abs(a[:, 0]).max()
    with pytest.raises(ParameterError, match="nominal"):
        MechanicalFeedforward(params, nominal="rigid")
