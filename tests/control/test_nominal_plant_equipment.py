"""NominalPlantEquipment: the nominal model (eq. 53) behind the I/O protocol."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from viscoarm.dynamics import nominal_model
from viscoarm.equipment.nominal_plant import IDEAL_COUNTS, NominalPlantEquipment
from viscoarm.equipment.protocol import (STATUS_DA_SATURATED, STATUS_OK, Equipment,
                                         counts_to_angle)
from viscoarm.errors import ParameterError
from viscoarm.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params("paper")


def test_protocol_and_reset(params):
    dev = NominalPlantEquipment(params)
    assert isinstance(dev, Equipment)
    rd = dev.reset(q0=(0.5, 1.5), seed=3)
    assert rd.t == 0.0 and rd.counts.dtype == np.int64 and rd.status == STATUS_OK
    np.testing.assert_allclose(counts_to_angle(rd.counts, dev.counts_per_rev), [0.5, 1.5],
                               atol=2 * np.pi / IDEAL_COUNTS)
    q = NominalPlantEquipment(params, encoders="quantised")
    assert q.counts_per_rev == (16384, 4096)
    rd = q.reset(q0=(0.5, 1.5))
    np.testing.assert_array_equal(rd.counts, np.rint(np.array([0.5, 1.5]) / (2 * np.pi)
                                                     * [16384, 4096]))
    dev.close()


def test_exact_integration_against_solve_ivp(params):
    nm = nominal_model(params)
    dev = NominalPlantEquipment(params)
    dev.reset(q0=(0.2, 1.0))
    v = np.array([0.8, -0.6])
    dev.write(v)
    tau = v * np.array([0.038, 0.00234])
    times = [0.003, 0.01, 0.0173, 0.5, 1.234]
    sol = solve_ivp(lambda t, x: np.r_[x[2:], (tau - nm.B * x[2:]) / nm.m_hat], (0, 1.234),
                    [0.2, 1.0, 0, 0], t_eval=times, rtol=1e-12, atol=1e-14)
    for i, t in enumerate(times):
        dev.wait_until(t)
        info = dev.read().info
        np.testing.assert_allclose(info["q_true"], sol.y[:2, i], rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(info["qd_true"], sol.y[2:, i], rtol=1e-9, atol=1e-13)
        np.testing.assert_allclose(info["tau"], tau)
    dev.wait_until(1.0)                                      # the past: nothing happens
    assert dev.read().t == 1.234


def test_many_small_waits_equal_one(params):
    a, b = NominalPlantEquipment(params), NominalPlantEquipment(params)
    for d in (a, b):
        d.reset(q0=(0, 0))
        d.write([1.0, 1.0])
    for t in np.linspace(0.001, 0.3, 300):
        a.wait_until(t)
    b.wait_until(0.3)
    np.testing.assert_allclose(a.read().info["q_true"], b.read().info["q_true"], rtol=1e-12)


def test_saturation_and_bad_input(params):
    dev = NominalPlantEquipment(params)
    dev.reset()
    dev.write([12.0, 0.0])
    assert dev.read().status & STATUS_DA_SATURATED
    np.testing.assert_allclose(dev.read().info["tau"], [10 * 0.038, 0.0])
    with pytest.raises(ParameterError, match="volts"):
        dev.write([np.nan, 0])
    with pytest.raises(ParameterError, match="encoders"):
        NominalPlantEquipment(params, encoders="perfect")


def test_without_friction(params):
    p = params.replace(**{"arm.B1": 0.0, "arm.B2": 0.0})
    dev = NominalPlantEquipment(p)
    dev.reset(q0=(0, 0))
    dev.write([1.0, 1.0])
    dev.wait_until(0.5)
    m = nominal_model(p).m_hat
    acc = np.array([0.038, 0.00234]) / m                   # torque per volt / inertia
    np.testing.assert_allclose(dev.read().info["q_true"], 0.5 * acc * 0.5**2, rtol=1e-12)
