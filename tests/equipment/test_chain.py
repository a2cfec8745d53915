"""The drive and sensing chain piece by piece (paper section 3.2.3, REFERENCE.md section 1)."""
from __future__ import annotations

import numpy as np
import pytest

from viscoarm.equipment import (STATUS_CURRENT_LIMIT, STATUS_DA_SATURATED, STATUS_OK,
                                angle_to_counts, counts_to_angle)
from viscoarm.equipment import chain
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.params import load_params

P = load_params("paper")
EQ = P.equipment
LSB = 20.0 / 4096                 # 12 bit over +-10 V


def test_da_quantisation_and_saturation():
    assert LSB == pytest.approx(4.88e-3, abs=5e-6)
    v = np.linspace(-12.0, 12.0, 200001)
    out = chain.da_convert(v, EQ)
    codes = out / LSB
    np.testing.assert_array_equal(codes, np.rint(codes))            # on the code lattice
    inside = (v > -10.0) & (v < 10.0 - LSB)
    assert np.abs(out - v)[inside].max() <= LSB / 2 + 1e-15
    assert out.min() == -10.0 and out.max() == 10.0 - LSB
    assert np.all(np.diff(out) >= 0)                                 # monotonic
    assert len(np.unique(out)) == 4096                               # all 12-bit codes reached
    np.testing.assert_array_equal(chain.da_convert([np.nan, np.inf, -np.inf], EQ), 0.0)
    # a different configuration: 16 bit over +-5 V
    eq16 = P.replace(**{"equipment.da_bits": 16, "equipment.da_range": 5.0}).equipment
    assert chain.da_convert(1.0, eq16) == pytest.approx(1.0, abs=10.0 / 2**16 / 2)
    assert chain.da_convert(9.0, eq16) == 5.0 - 10.0 / 2**16


def test_deadzone_piecewise():
    right, left, mr, ml = 0.2, -0.3, 1.5, 0.8
    v = np.array([-1.0, -0.3, -0.29999, 0.0, 0.19999, 0.2, 1.0])
    out = chain.deadzone(v, right, left, mr, ml)
    np.testing.assert_allclose(out, [ml * (-1.0 - left), 0.0, 0.0, 0.0, 0.0, 0.0,
                                     mr * (1.0 - right)], atol=1e-15)
    # continuous at the breaks, zero exactly inside the band
    band = np.linspace(left + 1e-9, right - 1e-9, 1001)
    assert np.all(chain.deadzone(band, right, left, mr, ml) == 0.0)


def test_motor_current_limit_and_torque():
    # joint 2: 0.1 A/V, limit 0.5 A -> reached at 5.2 V after the 0.2 V dead zone
    v_da = np.array([[3.0, 3.0], [-9.0, -9.0], [0.1, 0.1], [0.5, 6.0]])
    i, limited = chain.motor_current(v_da, EQ)
    expect = np.clip(0.1 * np.where(v_da > 0, v_da - 0.2, v_da + 0.2), -np.array([1.0, 0.5]),
                     np.array([1.0, 0.5]))
    expect[2] = 0.0
    np.testing.assert_allclose(i, expect, rtol=1e-14)
    np.testing.assert_array_equal(limited, [[False, False], [False, True], [False, False],
                                            [False, True]])
    assert np.abs(i[:, 1]).max() == 0.5
    v_out, tau, lim = chain.motor_torque(np.array([2.0, 7.0]), EQ)
    np.testing.assert_allclose(tau, np.array(EQ.Kt) * [0.1 * (v_out[0] - 0.2), 0.5], rtol=1e-14)
    assert list(lim) == [False, True]


def test_encoder_counts_quantised_as_configured():
    cpr = np.array([16384, 4096])
    assert tuple(EQ.encoder_counts) == (16384, 4096)
    np.testing.assert_array_equal(chain.encoder_counts([2 * np.pi, -np.pi], EQ), [16384, -2048])
    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, (1000, 2))
    c = chain.encoder_counts(q, EQ)
    assert c.dtype == np.int64
    err = q - counts_to_angle(c, cpr)
    lsb = 2 * np.pi / cpr
    assert np.all(np.abs(err) <= lsb / 2 + 1e-15)
    # the error is spread over the whole count (uniform: std LSB / sqrt(12))
    np.testing.assert_allclose(err.std(axis=0), lsb / np.sqrt(12), rtol=0.1)
    np.testing.assert_array_equal(c, angle_to_counts(q, cpr))
    # noise is added in counts before rounding
    np.testing.assert_array_equal(chain.encoder_counts([0.0, 0.0], EQ, noise=[0.6, -0.6]), [1, -1])
    other = P.replace(**{"equipment.encoder_counts": (1000, 360)}).equipment
    np.testing.assert_array_equal(chain.encoder_counts([np.pi, np.pi / 2], other), [500, 90])


def test_friction_opposes_motion():
    qd = np.array([[1.0, -2.0], [0.0, 0.0], [-1e-5, 1e-5]])
    f = chain.friction(qd, P)
    B, Fc, vc = np.array([P.arm.B1, P.arm.B2]), np.array(EQ.coulomb), EQ.coulomb_velocity
    np.testing.assert_allclose(f, B * qd + Fc * np.tanh(qd / vc), rtol=1e-14)
    assert np.all(f * qd >= 0)
    np.testing.assert_allclose(f[0], B * qd[0] + Fc * np.sign(qd[0]), rtol=1e-9)


# -- the chain inside the simulated equipment -----------------------------------------------
def _quiet(params):
    return params.replace(**{"equipment.encoder_noise": (0.0, 0.0)})


@pytest.mark.parametrize("preset,n_modes", [("paper", 0), ("flexible", 2)])
def test_voltage_inside_deadzone_moves_nothing(preset, n_modes):
    p = _quiet(load_params(preset))
    arm = SimulatedArm(p, n_modes=n_modes)
    r0 = arm.reset(q0=(0.52, 1.57))
    x0 = arm.state
    for k in range(100):                                         # 1 s at 100 Hz
        arm.write([0.19, -0.19] if k % 2 else [-0.15, 0.1])
        arm.wait_until((k + 1) * 0.01)
        r = arm.read()
        np.testing.assert_array_equal(r.counts, r0.counts)
        assert r.info["tau"].tolist() == [0.0, 0.0] and r.status == STATUS_OK
    np.testing.assert_array_equal(arm.state, x0)
    # just outside the band both joints move
    arm.write([0.25, -0.25])
    arm.wait_until(1.2)
    dq = arm.state[:2] - x0[:2]
    assert dq[0] > 1e-4 and dq[1] < -1e-4


def test_simulated_arm_chain_values_and_status():
    arm = SimulatedArm(_quiet(P), n_modes=0)
    arm.write([1.0, 1.0])
    v_da = np.rint(1.0 / LSB) * LSB
    r = arm.read()
    np.testing.assert_allclose(r.info["v_da"], [v_da, v_da])
    np.testing.assert_allclose(r.info["tau"], np.array(EQ.Kt) * 0.1 * (v_da - 0.2), rtol=1e-14)
    assert r.status == STATUS_OK
    arm.write([1.0, 6.0])                                          # elbow beyond 0.5 A
    r = arm.read()
    assert r.status == STATUS_CURRENT_LIMIT and r.info["tau"][1] == pytest.approx(0.5 * 0.0234)
    arm.write([12.0, -1.0])
    assert arm.read().status & STATUS_DA_SATURATED
    assert arm.read().info["v_da"][0] == 10.0 - LSB
    arm.write([-10.0, 0.0])                                        # -10 V is a code: no flag
    assert arm.read().status == STATUS_OK and arm.read().info["v_da"][0] == -10.0
    arm.write([10.0, 0.0])          # within the +-10 V range: the top code, no flag
    assert arm.read().status == STATUS_OK and arm.read().info["v_da"][0] == 10.0 - LSB
    arm.write([0.0, -10.001])
    assert arm.read().status == STATUS_DA_SATURATED | STATUS_CURRENT_LIMIT
    assert arm.read().info["v_da"][1] == -10.0
    arm.write([np.nan, 0.0])
    r = arm.read()
    assert r.status & STATUS_DA_SATURATED and r.info["tau"].tolist() == [0.0, 0.0]


def test_scalar_write_path_equals_chain_functions():
    """SimulatedArm.write uses a scalar fast path; it equals the numpy chain bit for bit."""
    p = P.replace(**{"equipment.deadzone_left": (-0.3, -0.1), "equipment.buffer_gain": (1.1, 0.9),
                     "equipment.deadzone_slope_left": (0.9, 1.2)})
    arm = SimulatedArm(p, n_modes=0)
    ref = SimulatedArm(p, n_modes=0, backend="reference")
    rng = np.random.default_rng(1)
    lsb = LSB
    special = [0.0, 0.2, -0.3, -0.1, 0.2 / 1.1, 10.0, -10.0, 10.0 - lsb, 10.0 - lsb / 2,
               -10.0 - lsb / 2, 0.5 * lsb, 1.5 * lsb, 1e300, -1e300, np.nan, np.inf, 5.0, 5.5]
    volts = list(zip(special, special[::-1])) + list(rng.uniform(-11, 11, (3000, 2)))
    for v in volts:
        arm.write(v)
        ref.write(v)
        v_da, tau, limited = chain.motor_torque(np.asarray(v, float), p.equipment)
        np.testing.assert_array_equal(arm.v_da, v_da)
        np.testing.assert_array_equal(arm.tau_m, tau)
        np.testing.assert_array_equal(ref.tau_m, tau)
        assert arm.status == ref.status
        assert bool(arm.status & STATUS_CURRENT_LIMIT) == bool(np.any(limited))
