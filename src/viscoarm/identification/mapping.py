"""From the identifiable voltage-level model back to a preset's physical fields.

Voltage and encoder data fix every inertia and both chain gains only up to one common factor
(:mod:`.regressor`). The preset keeps joint 1's chain gain ``g1 = Kt1 servo_gain1 buffer_gain1``
(the motor's catalogue torque constant and the assumed amplifier), which fixes the scale:

- ``a = A g1`` [kg m^2]; ``g2 = g1 / rho``, written as ``servo_gain[1]`` (the elbow's
  amplifier; Kt2 and the buffer gain stay); ``current_limit[1]`` moves with it, so that the
  amplifier saturates at the preset's voltage (not identified: the excitation stays below it);
- link 2 as a uniform rod of mass per length ``mu2`` with a tip mass ``m_tip`` and the
  preset's rotor inertias ``J_m``, ``J_L``: ``a3 / L1 = S2 = mu2 L2^2 / 2 + m_tip L2`` and
  ``a2 - J_m - J_L = mu2 L2^3 / 3 + m_tip L2^2`` give ``rho2 = mu2 / A2`` and ``tip_mass``; when
  the two do not fit a rod and a tip mass (a negative solution), the nearest nonnegative
  ``(mu2, m_tip, J_m)`` is taken (``scipy.optimize.nnls``) and the fit says how far it is;
- ``a1`` fixes the elbow motor mass ``m_e`` (``m_e L1^2`` dominates the shoulder's inertia);
- friction ``B = beta g``, ``Fc = phi g`` [N m s/rad, N m]; dead-zone breaks times the buffer
  gain (the driver's input) [V].

So ``M / g`` per joint row, the friction and the dead zone in volts, are the identified ones,
whatever the true scale; the absolute inertia [kg m^2] is only as right as the preset's ``g1``.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import nnls

from ..errors import InputFileError
from ..params import ArmParams, Params
from .regressor import VoltageModel, chain_gains


def link2_from_inertias(arm: ArmParams, a2: float, a3: float):
    """``(rho2, tip_mass, J_m)`` of link 2 for base inertias a2 = J2a, a3 = L1 S2 [kg m^2]
    (module docstring), and the relative misfit of the pair (0 when exact)."""
    L, L1 = arm.L2, arm.L1
    S2 = a3 / L1
    J2 = a2 - arm.J_m - arm.J_L
    mu = 6.0 * (L * S2 - J2) / L**3
    mt = (S2 - mu * L**2 / 2.0) / L
    if mu > 0 and mt >= 0:
        return mu / arm.A2, mt, arm.J_m, 0.0
    # nearest nonnegative (mu2, m_tip, J_m) in the scaled equations
    A = np.array([[L**2 / 2.0 / S2, L / S2, 0.0],
                  [L**3 / 3.0 / a2, L**2 / a2, 1.0 / a2]])
    b = np.array([1.0, (a2 - arm.J_L) / a2])
    x, misfit = nnls(A, b)
    return x[0] / arm.A2, x[1], x[2], float(misfit)


def arm_from_model(base: Params, model: VoltageModel, *, EI2: float | None = None,
                   C1: float | None = None, n_modes: int | None = None) -> tuple[ArmParams, dict]:
    """The arm section implied by ``model`` with ``base``'s scale and geometry.

    Returns
    -------
    arm : ArmParams
    info : dict
        ``misfit`` of the link-2 pair (relative, 0 = exact) and the absolute inertias ``a``.

    Raises
    ------
    InputFileError
        If the estimate cannot be an arm (negative inertia left for the shoulder).
    """
    g1 = chain_gains(base)[0]
    a = model.p[:3] * g1
    arm = base.arm
    if not (a[1] > 0 and a[2] > 0):
        raise InputFileError(f"identification: expected positive inertias a2, a3 of link 2, got "
                             f"{a[1]:.3g}, {a[2]:.3g} kg m^2 (data without excitation of the "
                             f"elbow?)")
    rho2, mt, J_m, misfit = link2_from_inertias(arm, a[1], a[2])
    link2 = dataclasses.replace(arm, rho2=float(rho2), tip_mass=float(mt), J_m=float(J_m))
    rest = a[0] - link2.J2_axis - link2.m2_total * arm.L1**2
    m_e = (rest - arm.I_s - arm.I_e - arm.J1) / arm.L1**2
    if m_e <= 0:
        raise InputFileError(f"identification: expected the shoulder's inertia a1 = {a[0]:.4g} "
                             f"kg m^2 to exceed what link 2 carries, got an elbow motor mass "
                             f"{m_e:.3g} kg (data without excitation of the shoulder?)")
    changes = dict(m_e=float(m_e), B1=float(model.p[3] * g1),
                   B2=float(model.p[6] * g1 / model.p[5]))
    if EI2 is not None:
        changes["EI2"] = float(EI2)
    if C1 is not None:
        changes["C1"] = float(C1)
    if n_modes is not None:
        changes["n_modes"] = int(n_modes)
    return dataclasses.replace(link2, **changes), {"misfit": misfit, "a": a.tolist()}


def params_from_model(base: Params, model: VoltageModel, *, encoder_noise=None,
                      EI2: float | None = None, C1: float | None = None,
                      n_modes: int | None = None, name: str | None = None) -> Params:
    """The whole parameter set implied by ``model`` (module docstring), ``base`` elsewhere."""
    arm, _ = arm_from_model(base, model, EI2=EI2, C1=C1, n_modes=n_modes)
    eq = base.equipment
    g = chain_gains(base)
    g2 = g[0] / model.p[5]
    servo2 = g2 / (eq.Kt[1] * eq.buffer_gain[1] * eq.deadzone_slope_right[1])
    buf = np.asarray(eq.buffer_gain, float)
    # the amplifier's saturation voltage (current limit over gain) is the preset's, not
    # identified: the current limit moves with the gain
    limit2 = eq.current_limit[1] * servo2 / eq.servo_gain[1]
    changes = dict(servo_gain=(float(eq.servo_gain[0]), float(servo2)),
                   current_limit=(float(eq.current_limit[0]), float(limit2)),
                   coulomb=(float(model.p[4] * g[0]), float(model.p[7] * g2)),
                   deadzone_right=tuple(float(x) for x in model.deadzone_right * buf),
                   deadzone_left=tuple(float(x) for x in model.deadzone_left * buf))
    if encoder_noise is not None:
        changes["encoder_noise"] = tuple(float(x) for x in encoder_noise)
    equipment = dataclasses.replace(eq, **changes)
    return dataclasses.replace(base, arm=arm, equipment=equipment,
                               name=base.name if name is None else name)
