"""The drive and sensing chain of the equipment as pure functions (paper section 3.2.3).

PC -> DA board (quantise, saturate) -> buffer amplifier (gain) -> motor driver dead zone
(Tao & Kokotovic 1994) -> servo amplifier (voltage to current, current limit) -> torque constant
-> joint; encoder angle -> quadrature counts. All arrays are per joint, shape (..., 2).
"""
from __future__ import annotations

import numpy as np

from ..params import EquipmentParams
from .protocol import STATUS_CURRENT_LIMIT, STATUS_DA_SATURATED, STATUS_OK


def da_convert(volts, eq: EquipmentParams) -> np.ndarray:
    """DA board output [V]: bipolar ``da_bits`` converter over +-``da_range``.

    Codes run from -2^(bits-1) to 2^(bits-1) - 1, LSB = 2 da_range / 2^bits, so the output
    saturates at -da_range and +da_range - LSB. Non-finite commands give 0 V.
    """
    v = np.asarray(volts, dtype=float)
    lsb = 2.0 * eq.da_range / 2**eq.da_bits
    half = 2 ** (eq.da_bits - 1)
    with np.errstate(over="ignore"):    # |v| near float max: the code saturates anyway
        codes = np.clip(np.rint(np.nan_to_num(v, nan=0.0, posinf=0.0, neginf=0.0) / lsb),
                        -half, half - 1)
    return codes * lsb


def deadzone(v, right, left, slope_right, slope_left) -> np.ndarray:
    """Dead zone (paper section 3.2.4; REFERENCE.md section 1) [V]:
    ``m_r (v - b_r)`` for ``v >= b_r``, ``0`` for ``b_l < v < b_r``, ``m_l (v - b_l)`` for ``v <= b_l``."""
    v = np.asarray(v, float)
    return np.where(v >= right, slope_right * (v - right),
                    np.where(v <= left, slope_left * (v - left), 0.0))


def motor_current(v_da, eq: EquipmentParams) -> tuple[np.ndarray, np.ndarray]:
    """Servo amplifier current [A] for DA output ``v_da`` [V], and a bool mask of joints at the
    current limit. Buffer gain, then the driver dead zone, then transconductance and limit."""
    vb = np.asarray(eq.buffer_gain) * np.asarray(v_da, float)
    vd = deadzone(vb, np.asarray(eq.deadzone_right), np.asarray(eq.deadzone_left),
                  np.asarray(eq.deadzone_slope_right), np.asarray(eq.deadzone_slope_left))
    i = np.asarray(eq.servo_gain) * vd
    lim = np.asarray(eq.current_limit)
    return np.clip(i, -lim, lim), np.abs(i) >= lim


def motor_torque(volts, eq: EquipmentParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full command chain: volts [V] -> (DA output [V], motor torque [N m], current-limited mask)."""
    v_da = da_convert(volts, eq)
    i, limited = motor_current(v_da, eq)
    return v_da, np.asarray(eq.Kt) * i, limited


def write_status(volts, limited, eq: EquipmentParams) -> int:
    """Status bits of a write: ``STATUS_CURRENT_LIMIT`` when a servo amplifier is at its limit
    (``limited`` from :func:`motor_torque`), ``STATUS_DA_SATURATED`` when a command is not
    finite or beyond +-da_range."""
    v = np.asarray(volts, float)
    status = STATUS_OK
    if np.any(limited):
        status |= STATUS_CURRENT_LIMIT
    if np.any(~np.isfinite(v) | (np.abs(v) > eq.da_range)):
        status |= STATUS_DA_SATURATED
    return status


def encoder_counts(q, eq: EquipmentParams, noise=None) -> np.ndarray:
    """Quadrature counts (int64) of angles ``q`` [rad]; ``noise`` [counts] is added before rounding."""
    c = np.asarray(q, float) * np.asarray(eq.encoder_counts, float) / (2 * np.pi)
    if noise is not None:
        c = c + noise
    return np.rint(c).astype(np.int64)


def friction(qd, params) -> np.ndarray:
    """Joint friction torque [N m] opposing motion: B qd + Fc tanh(qd / v_c) (smooth Coulomb)."""
    a, eq = params.arm, params.equipment
    qd = np.asarray(qd, float)
    return (np.array([a.B1, a.B2]) * qd
            + np.asarray(eq.coulomb) * np.tanh(qd / eq.coulomb_velocity))
