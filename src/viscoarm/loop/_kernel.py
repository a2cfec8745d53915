"""numba kernels of the fused closed loop (:mod:`viscoarm.loop.fused`).

One compiled function runs a whole closed-loop run: encoder read (pre-drawn noise), velocity
estimator, 2x2 feedback, planned feedforward, operator loop, output clip, DA converter, buffer,
dead zone, servo amplifier limit, torque constant, joint friction and the arm's integrator, tick
after tick, with the arithmetic of the plain objects written out in the same order
(:class:`~viscoarm.equipment.simulated.SimulatedArm`, :class:`~viscoarm.control.system.ControlSystem`,
:mod:`viscoarm.control.operators`, :func:`~viscoarm.loop.reference.run_closed_loop`).

Packed arrays (built in :mod:`.fastloop`):

``eqp`` (float64, 28): [0] DA LSB [V], [1] half = 2^(bits-1), [2] DA range [V],
[3:5] buffer gain, [5:7] dead-zone right break [V], [7:9] left break [V], [9:11] right slope,
[11:13] left slope, [13:15] servo gain [A/V], [15:17] current limit [A], [17:19] Kt [N m/A],
[19:21] encoder counts/rev, [21] h_target [s] (RK4 substep bound), [22] runner dt [s],
[23] implicit step [s] (ROS2), [24] integrator code (0 RK4, 1 ROS2, 2 EXP4), [25] EXP4 error
per step [rad/s], [26] EXP4 largest step [s], [27] EXP4 first step [s] (1 / omega_max).

``ctl`` (float64, 17): [0:4] R row-major [N m/rad], [4:8] D row-major [N m s/rad],
[8:10] chain gain Kt servo buffer [N m/V], [10] RC coefficient a, [11] estimator dt [s],
[12:14] volt limit [V], [14] operator mode (0 none, 1 coprime, 2 observer, 3 both),
[15] k, [16] unused.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..equipment.kernels import flex1_accel as _flex1_accel
from ..equipment.kernels import flex1_accel_f as _flex1_accel_f
from ..equipment.kernels import rk4_inplace
from ..equipment.expint import exp4_flex1_inplace, exp4_inplace
from ..equipment.ros2 import BLOWUP, ROS2_GAMMA, ros2_inplace

INTEGRATOR_CODES = {"rk4": 0, "ros2": 1, "exp4": 2}
OPERATOR_CODES = {None: 0, "coprime": 1, "observer": 2, "both": 3}


# ----------------------------------------------------------------------------------- integrators
@njit(cache=True, inline="always")
def _rigid_accel(th2, t1d, t2d, tau0, tau1, a11, b11, J2a, LS):
    """Rigid-arm accelerations, the n = 0 branch of ``kernels._accel_into`` written with
    scalars (same operations in the same order: a11 = (hub1 + J2a) + m2 L1^2, b11 = 2 L1 S2,
    LS = L1 S2)."""
    c2 = math.cos(th2)
    s2 = math.sin(th2)
    hh = LS * s2
    m11 = a11 + b11 * c2
    m12 = J2a + LS * c2
    m22 = J2a
    r1 = tau0 + hh * (2.0 * t1d * t2d + t2d * t2d)
    r2 = tau1 - hh * t1d * t1d
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


@njit(cache=True)
def _rk4_rigid_inplace(y, tau_m, fric, c, h, nsub):
    """``nsub`` RK4 steps of the rigid arm (dof 2) in place, scalar code: the same numbers as
    :func:`rk4_inplace` (bit for bit, tested) at a third of the cost."""
    hub1, J2a, m2L1sq, L1, S2 = c[1], c[2], c[3], c[4], c[5]
    a11 = hub1 + J2a + m2L1sq
    b11 = 2.0 * L1 * S2
    LS = L1 * S2
    B1, B2, F1, F2, vc = fric[0], fric[1], fric[2], fric[3], fric[4]
    T0, T1 = tau_m[0], tau_m[1]
    x0, x1, x2, x3 = y[0], y[1], y[2], y[3]
    for _ in range(nsub):
        a0, a1 = _rigid_accel(x1, x2, x3, T0 - B1 * x2 - F1 * math.tanh(x2 / vc),
                              T1 - B2 * x3 - F2 * math.tanh(x3 / vc), a11, b11, J2a, LS)
        k10, k11, k12, k13 = x2, x3, a0, a1
        p1 = x1 + 0.5 * h * k11
        p2 = x2 + 0.5 * h * k12
        p3 = x3 + 0.5 * h * k13
        a0, a1 = _rigid_accel(p1, p2, p3, T0 - B1 * p2 - F1 * math.tanh(p2 / vc),
                              T1 - B2 * p3 - F2 * math.tanh(p3 / vc), a11, b11, J2a, LS)
        k20, k21, k22, k23 = p2, p3, a0, a1
        p1 = x1 + 0.5 * h * k21
        p2 = x2 + 0.5 * h * k22
        p3 = x3 + 0.5 * h * k23
        a0, a1 = _rigid_accel(p1, p2, p3, T0 - B1 * p2 - F1 * math.tanh(p2 / vc),
                              T1 - B2 * p3 - F2 * math.tanh(p3 / vc), a11, b11, J2a, LS)
        k30, k31, k32, k33 = p2, p3, a0, a1
        p1 = x1 + h * k31
        p2 = x2 + h * k32
        p3 = x3 + h * k33
        a0, a1 = _rigid_accel(p1, p2, p3, T0 - B1 * p2 - F1 * math.tanh(p2 / vc),
                              T1 - B2 * p3 - F2 * math.tanh(p3 / vc), a11, b11, J2a, LS)
        k40, k41, k42, k43 = p2, p3, a0, a1
        x0 = x0 + (h / 6.0) * (k10 + 2.0 * k20 + 2.0 * k30 + k40)
        x1 = x1 + (h / 6.0) * (k11 + 2.0 * k21 + 2.0 * k31 + k41)
        x2 = x2 + (h / 6.0) * (k12 + 2.0 * k22 + 2.0 * k32 + k42)
        x3 = x3 + (h / 6.0) * (k13 + 2.0 * k23 + 2.0 * k33 + k43)
    y[0] = x0
    y[1] = x1
    y[2] = x2
    y[3] = x3


@njit(cache=True)
def _rk4_flex1_inplace(y, tau_m, fric, c, h, nsub):
    """``nsub`` RK4 steps of the one-mode arm (dof 3) in place, scalar code: the same numbers
    as :func:`rk4_inplace` (bit for bit, tested) at about a quarter of the cost. Returns False
    (stopped) when a state component leaves |x| < 1e6."""
    B1, B2, F1, F2, vc = fric[0], fric[1], fric[2], fric[3], fric[4]
    T0, T1 = tau_m[0], tau_m[1]
    x0, x1, x2, x3, x4, x5 = y[0], y[1], y[2], y[3], y[4], y[5]
    ok = True
    for _ in range(nsub):
        a0, a1, a2 = _flex1_accel(x1, x2, x3, x4, x5, T0 - B1 * x3 - F1 * math.tanh(x3 / vc),
                                  T1 - B2 * x4 - F2 * math.tanh(x4 / vc), c)
        k10, k11, k12, k13, k14, k15 = x3, x4, x5, a0, a1, a2
        p1 = x1 + 0.5 * h * k11
        p2 = x2 + 0.5 * h * k12
        p3 = x3 + 0.5 * h * k13
        p4 = x4 + 0.5 * h * k14
        p5 = x5 + 0.5 * h * k15
        a0, a1, a2 = _flex1_accel(p1, p2, p3, p4, p5, T0 - B1 * p3 - F1 * math.tanh(p3 / vc),
                                  T1 - B2 * p4 - F2 * math.tanh(p4 / vc), c)
        k20, k21, k22, k23, k24, k25 = p3, p4, p5, a0, a1, a2
        p1 = x1 + 0.5 * h * k21
        p2 = x2 + 0.5 * h * k22
        p3 = x3 + 0.5 * h * k23
        p4 = x4 + 0.5 * h * k24
        p5 = x5 + 0.5 * h * k25
        a0, a1, a2 = _flex1_accel(p1, p2, p3, p4, p5, T0 - B1 * p3 - F1 * math.tanh(p3 / vc),
                                  T1 - B2 * p4 - F2 * math.tanh(p4 / vc), c)
        k30, k31, k32, k33, k34, k35 = p3, p4, p5, a0, a1, a2
        p1 = x1 + h * k31
        p2 = x2 + h * k32
        p3 = x3 + h * k33
        p4 = x4 + h * k34
        p5 = x5 + h * k35
        a0, a1, a2 = _flex1_accel(p1, p2, p3, p4, p5, T0 - B1 * p3 - F1 * math.tanh(p3 / vc),
                                  T1 - B2 * p4 - F2 * math.tanh(p4 / vc), c)
        k40, k41, k42, k43, k44, k45 = p3, p4, p5, a0, a1, a2
        x0 = x0 + (h / 6.0) * (k10 + 2.0 * k20 + 2.0 * k30 + k40)
        x1 = x1 + (h / 6.0) * (k11 + 2.0 * k21 + 2.0 * k31 + k41)
        x2 = x2 + (h / 6.0) * (k12 + 2.0 * k22 + 2.0 * k32 + k42)
        x3 = x3 + (h / 6.0) * (k13 + 2.0 * k23 + 2.0 * k33 + k43)
        x4 = x4 + (h / 6.0) * (k14 + 2.0 * k24 + 2.0 * k34 + k44)
        x5 = x5 + (h / 6.0) * (k15 + 2.0 * k25 + 2.0 * k35 + k45)
        if not (abs(x0) < BLOWUP and abs(x1) < BLOWUP and abs(x2) < BLOWUP
                and abs(x3) < BLOWUP and abs(x4) < BLOWUP and abs(x5) < BLOWUP):
            ok = False
            break
    y[0] = x0
    y[1] = x1
    y[2] = x2
    y[3] = x3
    y[4] = x4
    y[5] = x5
    return ok


@njit(cache=True)
def _ros2_flex1_inplace(y, tau_m, fric, fric_j, c, h, nsub):
    """:func:`ros2_inplace` for the one-mode arm (dof 3), scalar code with the structure of the
    Jacobian used: ``J = [[0, I], [Aq, Av]]`` (the kinematic rows are exact, and the dynamics do
    not depend on theta1, so ``Aq[:, 0] = 0``), so that ``W k = f`` reduces to the 3x3 system
    ``(I - g h Av - (g h)^2 Aq) k_v = f_v + g h Aq f_q``, ``k_q = f_q + g h k_v``.

    Acceleration columns of J by the same finite differences as :func:`ros2_inplace` (5 instead
    of 6 evaluations); equal to it up to the finite-difference rounding of the generic kernel's
    kinematic rows (~2e-12 at h = 1 ms, ~2e-9 for one 10 ms step; tests). Returns False
    (stopped) when a state component leaves |x| < 1e6.
    """
    gh = ROS2_GAMMA * h
    T0, T1 = tau_m[0], tau_m[1]
    x0, x1, x2, x3, x4, x5 = y[0], y[1], y[2], y[3], y[4], y[5]
    # ---- Jacobian of the accelerations (viscous friction only) at the start of the call ----
    b0, b1, b2 = _flex1_accel_f(x1, x2, x3, x4, x5, T0, T1, fric_j, c)
    d = 1e-7 * (1.0 + abs(x1))
    a0, a1, a2 = _flex1_accel_f(x1 + d, x2, x3, x4, x5, T0, T1, fric_j, c)
    q01, q11, q21 = (a0 - b0) / d, (a1 - b1) / d, (a2 - b2) / d
    d = 1e-7 * (1.0 + abs(x2))
    a0, a1, a2 = _flex1_accel_f(x1, x2 + d, x3, x4, x5, T0, T1, fric_j, c)
    q02, q12, q22 = (a0 - b0) / d, (a1 - b1) / d, (a2 - b2) / d
    d = 1e-7 * (1.0 + abs(x3))
    a0, a1, a2 = _flex1_accel_f(x1, x2, x3 + d, x4, x5, T0, T1, fric_j, c)
    v00, v10, v20 = (a0 - b0) / d, (a1 - b1) / d, (a2 - b2) / d
    d = 1e-7 * (1.0 + abs(x4))
    a0, a1, a2 = _flex1_accel_f(x1, x2, x3, x4 + d, x5, T0, T1, fric_j, c)
    v01, v11, v21 = (a0 - b0) / d, (a1 - b1) / d, (a2 - b2) / d
    d = 1e-7 * (1.0 + abs(x5))
    a0, a1, a2 = _flex1_accel_f(x1, x2, x3, x4, x5 + d, T0, T1, fric_j, c)
    v02, v12, v22 = (a0 - b0) / d, (a1 - b1) / d, (a2 - b2) / d
    # ---- the 3x3 matrix I - g h Av - (g h)^2 Aq and its inverse (adjugate / determinant) ----
    g2 = gh * gh
    m00 = 1.0 - gh * v00
    m01 = -gh * v01 - g2 * q01
    m02 = -gh * v02 - g2 * q02
    m10 = -gh * v10
    m11 = 1.0 - gh * v11 - g2 * q11
    m12 = -gh * v12 - g2 * q12
    m20 = -gh * v20
    m21 = -gh * v21 - g2 * q21
    m22 = 1.0 - gh * v22 - g2 * q22
    c00 = m11 * m22 - m12 * m21
    c01 = m02 * m21 - m01 * m22
    c02 = m01 * m12 - m02 * m11
    det = m00 * c00 + m10 * c01 + m20 * c02
    i00 = c00 / det
    i01 = c01 / det
    i02 = c02 / det
    i10 = (m12 * m20 - m10 * m22) / det
    i11 = (m00 * m22 - m02 * m20) / det
    i12 = (m02 * m10 - m00 * m12) / det
    i20 = (m10 * m21 - m11 * m20) / det
    i21 = (m01 * m20 - m00 * m21) / det
    i22 = (m00 * m11 - m01 * m10) / det
    ok = True
    for _ in range(nsub):
        # stage 1: W k1 = f(y)
        f3, f4, f5 = _flex1_accel_f(x1, x2, x3, x4, x5, T0, T1, fric, c)
        r0 = f3 + gh * (q01 * x4 + q02 * x5)
        r1 = f4 + gh * (q11 * x4 + q12 * x5)
        r2 = f5 + gh * (q21 * x4 + q22 * x5)
        k13 = i00 * r0 + i01 * r1 + i02 * r2
        k14 = i10 * r0 + i11 * r1 + i12 * r2
        k15 = i20 * r0 + i21 * r1 + i22 * r2
        k10 = x3 + gh * k13
        k11 = x4 + gh * k14
        k12 = x5 + gh * k15
        # stage 2: W k2 = f(y + h k1) - 2 k1
        p1 = x1 + h * k11
        p2 = x2 + h * k12
        p3 = x3 + h * k13
        p4 = x4 + h * k14
        p5 = x5 + h * k15
        f3, f4, f5 = _flex1_accel_f(p1, p2, p3, p4, p5, T0, T1, fric, c)
        e0 = p3 - 2.0 * k10
        e1 = p4 - 2.0 * k11
        e2 = p5 - 2.0 * k12
        r0 = (f3 - 2.0 * k13) + gh * (q01 * e1 + q02 * e2)
        r1 = (f4 - 2.0 * k14) + gh * (q11 * e1 + q12 * e2)
        r2 = (f5 - 2.0 * k15) + gh * (q21 * e1 + q22 * e2)
        k23 = i00 * r0 + i01 * r1 + i02 * r2
        k24 = i10 * r0 + i11 * r1 + i12 * r2
        k25 = i20 * r0 + i21 * r1 + i22 * r2
        k20 = e0 + gh * k23
        k21 = e1 + gh * k24
        k22 = e2 + gh * k25
        x0 = x0 + 1.5 * h * k10 + 0.5 * h * k20
        x1 = x1 + 1.5 * h * k11 + 0.5 * h * k21
        x2 = x2 + 1.5 * h * k12 + 0.5 * h * k22
        x3 = x3 + 1.5 * h * k13 + 0.5 * h * k23
        x4 = x4 + 1.5 * h * k14 + 0.5 * h * k24
        x5 = x5 + 1.5 * h * k15 + 0.5 * h * k25
        if not (abs(x0) < BLOWUP and abs(x1) < BLOWUP and abs(x2) < BLOWUP
                and abs(x3) < BLOWUP and abs(x4) < BLOWUP and abs(x5) < BLOWUP):
            ok = False
            break
    y[0] = x0
    y[1] = x1
    y[2] = x2
    y[3] = x3
    y[4] = x4
    y[5] = x5
    return ok


@njit(cache=True)
def ros2_flex1_advance(x, tau_m, fric, fric_j, c, h, nsub):
    """Allocating wrapper of :func:`_ros2_flex1_inplace` (tests): new state after ``nsub`` steps."""
    y = x.copy()
    _ros2_flex1_inplace(y, tau_m, fric, fric_j, c, h, nsub)
    return y


# ----------------------------------------------------------------------------------- LTI operator
@njit(cache=True)
def _lti_step(b, a, z, x0, x1, out):
    """One tick of two SISO filters in direct form II transposed (LTIOperator.step):
    inputs (x0, x1), states ``z`` (2, nb - 1) updated, outputs into ``out`` (2,)."""
    nz = z.shape[1]
    for j in range(2):
        x = x0 if j == 0 else x1
        if nz == 0:
            out[j] = b[j, 0] * x
            continue
        yj = b[j, 0] * x + z[j, 0]
        for i in range(nz - 1):
            z[j, i] = z[j, i + 1] + (b[j, i + 1] * x - a[j, i + 1] * yj)
        z[j, nz - 1] = 0.0 + (b[j, nz] * x - a[j, nz] * yj)
        out[j] = yj


# ----------------------------------------------------------------------------------- chain
@njit(cache=True)
def _write(v0, v1, eqp, tau_m):
    """DA -> buffer -> dead zone -> servo amplifier (limit) -> Kt (chain.motor_torque);
    motor torque into ``tau_m`` (2,), returns the status bit mask."""
    status = 0
    lsb = eqp[0]
    half = eqp[1]
    for j in range(2):
        v = v0 if j == 0 else v1
        if not math.isfinite(v) or abs(v) > eqp[2]:
            status |= 2
        vv = v if math.isfinite(v) else 0.0
        code = np.rint(vv / lsb)
        if code < -half:
            code = -half
        elif code > half - 1.0:
            code = half - 1.0
        v_da = code * lsb
        vb = eqp[3 + j] * v_da
        if vb >= eqp[5 + j]:
            vd = eqp[9 + j] * (vb - eqp[5 + j])
        elif vb <= eqp[7 + j]:
            vd = eqp[11 + j] * (vb - eqp[7 + j])
        else:
            vd = 0.0
        i = eqp[13 + j] * vd
        lim = eqp[15 + j]
        if abs(i) >= lim:
            status |= 1
        if i < -lim:
            i = -lim
        elif i > lim:
            i = lim
        tau_m[j] = eqp[17 + j] * i
    return status


@njit(cache=True)
def operator_volts(mode, kk, r0, r1, g0, g1, Sb, Sa, zS, e0, e1, s_y, SPb, SPa, zSP, ul0, ul1,
                   sp_out):
    """One tick of the operator loop (eq. 53-59) around the controller's torque ``r`` [N m]:
    ``mode`` 1 coprime (S, R with ``kk``), 2 observer, 3 both; ``e`` = measured - start angles
    [rad] into S (state ``zS``, output ``s_y``); the torque u is clipped to ``+-ul`` [N m] and
    fed to the plant model (state ``zSP``, output ``sp_out``). Returns the loop's share of the
    command ``((u - r) / g)`` [V] per joint (``g`` the chain gains [N m/V])."""
    _lti_step(Sb, Sa, zS, e0, e1, s_y)
    if mode == 1 or mode == 3:
        us0 = (r0 - kk * s_y[0]) / (1.0 - kk)
        us1 = (r1 - kk * s_y[1]) / (1.0 - kk)
    else:
        us0 = r0
        us1 = r1
    if mode == 2 or mode == 3:
        pk0 = zSP[0, 0] if zSP.shape[1] > 0 else 0.0
        pk1 = zSP[1, 0] if zSP.shape[1] > 0 else 0.0
        u0 = us0 - (s_y[0] - pk0)
        u1 = us1 - (s_y[1] - pk1)
    else:
        u0 = us0
        u1 = us1
    u0 = _clip(u0, -ul0, ul0)
    u1 = _clip(u1, -ul1, ul1)
    _lti_step(SPb, SPa, zSP, u0, u1, sp_out)
    return (u0 - r0) / g0, (u1 - r1) / g1


@njit(cache=True)
def _clip(x, lo, hi):
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


# ----------------------------------------------------------------------------------- the loop
@njit(cache=True)
def advance(y, tau_m, fric, fric_j, c, span, ns, eqp, integ, dof, tmp, k1, k2, k3, k4, B, rhs, L,
            wk, W, piv, stats):
    """Let the arm's state ``y`` run ``span`` [s] under the held motor torque ``tau_m`` [N m] in
    place, with the integrator of code ``integ`` (0 RK4, 1 ROS2, 2 EXP4; ``ns`` substeps of the
    fixed-step ones, EXP4 adaptive from ``eqp[25:28]``): the scalar kernels for the rigid and
    one-mode arms, the array kernels for more modes. EXP4 on the rigid arm is RK4. A span EXP4
    finds no step for is stopped as a blow-up (``y[0] = nan``). One dispatch for the fused loop
    and the batch loop (:mod:`.batch_kernel`)."""
    h = span / ns
    if integ != 1 and dof == 2:            # RK4, and EXP4 on the rigid arm
        _rk4_rigid_inplace(y, tau_m, fric, c, h, ns)
    elif integ == 2:
        if dof == 3:
            ok = exp4_flex1_inplace(y, tau_m, fric, c, span, eqp[25], eqp[26], eqp[27], stats)
        else:
            ok = exp4_inplace(y, tau_m, fric, c, span, eqp[25], eqp[26], eqp[27], stats)
        if not ok:
            y[0] = np.nan
    elif integ == 0 and dof == 3:
        _rk4_flex1_inplace(y, tau_m, fric, c, h, ns)
    elif integ == 0:
        rk4_inplace(y, tau_m, fric, c, h, ns, tmp, k1, k2, k3, k4, B, rhs, L, wk, BLOWUP)
    elif dof == 3:
        _ros2_flex1_inplace(y, tau_m, fric, fric_j, c, h, ns)
    else:
        ros2_inplace(y, tau_m, fric, fric_j, c, h, ns, tmp, k1, k2, k3, k4, W, piv, B, rhs, L,
                     wk)


@njit(cache=True)
def closed_loop(x0, c, fric, fric_j, eqp, nsub, ctl, ref_q, ref_qd, plan, noise,
                Sb, Sa, SPb, SPa, u_limit, q_meas, q_true, qd_est, volts, v_fb, v_op, tau,
                status, modes):
    """Run the fused closed loop; fills the per-tick logs (n, 2) / (n,) and the modal tip
    deflections ``modes`` (n, dof - 2) [m] at each read, and returns ``(ticks_done, flag)``
    with flag 0 ok, 1 non-finite or blown-up state (run stopped).

    ``nsub`` (n,) int64: substeps of tick k (the SimulatedArm rule for RK4, or the implicit
    step count for ROS2; EXP4 chooses its own steps, and is RK4 on the rigid arm); ``noise``
    (n + 1, 2) [counts]: the encoder noise of the reads in order (reset, ticks 1..n-1, final).
    """
    n = ref_q.shape[0]
    m = x0.shape[0]
    dof = m // 2
    y = x0.copy()
    tmp = np.empty(m)
    k1 = np.empty(m)
    k2 = np.empty(m)
    k3 = np.empty(m)
    k4 = np.empty(m)
    W = np.empty((m, m))
    piv = np.empty(m, np.int64)
    B = np.zeros((dof, dof))
    L = np.zeros((dof, dof))
    rhs = np.zeros(dof)
    wk = np.zeros(dof)
    tau_m = np.zeros(2)
    stats = np.zeros(2)
    s_y = np.zeros(2)
    sp_out = np.zeros(2)
    zS = np.zeros((2, Sb.shape[1] - 1))
    zSP = np.zeros((2, SPb.shape[1] - 1))
    cpr0, cpr1 = eqp[19], eqp[20]
    two_pi = 2.0 * np.pi
    dt, integ = eqp[22], int(eqp[24])          # [21] h_target, [23] h_imp: in nsub
    R00, R01, R10, R11 = ctl[0], ctl[1], ctl[2], ctl[3]
    D00, D01, D10, D11 = ctl[4], ctl[5], ctl[6], ctl[7]
    g0, g1 = ctl[8], ctl[9]
    a_rc, dt_est = ctl[10], ctl[11]
    lim0, lim1 = ctl[12], ctl[13]
    mode = int(ctl[14])
    kk = ctl[15]
    qp0 = x0[0]          # velocity estimator state: previous angle (reset(q0)) and output
    qp1 = x0[1]
    ye0 = 0.0
    ye1 = 0.0
    qo0 = x0[0]          # operator reference posture q0
    qo1 = x0[1]
    st = 0
    t_dev = 0.0
    flag = 0
    done = 0
    for k in range(n):
        # ---- read (encoder counts with the k-th noise sample) ----
        q_true[k, 0] = y[0]
        q_true[k, 1] = y[1]
        for j in range(dof - 2):
            modes[k, j] = y[2 + j]
        if k > 0:
            tau[k - 1, 0] = tau_m[0]
            tau[k - 1, 1] = tau_m[1]
        cnt0 = np.rint(y[0] * cpr0 / two_pi + noise[k, 0])
        cnt1 = np.rint(y[1] * cpr1 / two_pi + noise[k, 1])
        q0m = two_pi * cnt0 / cpr0
        q1m = two_pi * cnt1 / cpr1
        q_meas[k, 0] = q0m
        q_meas[k, 1] = q1m
        status[k] = st
        # ---- controller: velocity estimate, feedback, feedforward, operator, clip ----
        xd0 = (q0m - qp0) / dt_est
        xd1 = (q1m - qp1) / dt_est
        ye0 = ye0 + a_rc * (xd0 - ye0)
        ye1 = ye1 + a_rc * (xd1 - ye1)
        qp0 = q0m
        qp1 = q1m
        qd_est[k, 0] = ye0
        qd_est[k, 1] = ye1
        e0 = ref_q[k, 0] - q0m
        e1 = ref_q[k, 1] - q1m
        ed0 = ref_qd[k, 0] - ye0
        ed1 = ref_qd[k, 1] - ye1
        tc0 = (e0 * R00 + e1 * R01) + (ed0 * D00 + ed1 * D01)
        tc1 = (e0 * R10 + e1 * R11) + (ed0 * D10 + ed1 * D11)
        vc0 = tc0 / g0
        vc1 = tc1 / g1
        vf0 = plan[k, 0]
        vf1 = plan[k, 1]
        vo0 = 0.0
        vo1 = 0.0
        if mode != 0:
            vo0, vo1 = operator_volts(mode, kk, tc0 + vf0 * g0, tc1 + vf1 * g1, g0, g1, Sb, Sa,
                                      zS, q0m - qo0, q1m - qo1, s_y, SPb, SPa, zSP,
                                      u_limit[0], u_limit[1], sp_out)
        v0 = _clip(vc0 + vf0 + vo0, -lim0, lim0)
        v1 = _clip(vc1 + vf1 + vo1, -lim1, lim1)
        volts[k, 0] = v0
        volts[k, 1] = v1
        v_fb[k, 0] = vc0
        v_fb[k, 1] = vc1
        v_op[k, 0] = vo0
        v_op[k, 1] = vo1
        # ---- write, then let the arm run to (k + 1) dt ----
        st = _write(v0, v1, eqp, tau_m)
        t_next = (k + 1) * dt
        span = t_next - t_dev
        if span > 1e-12:
            ns = nsub[k]
            advance(y, tau_m, fric, fric_j, c, span, ns, eqp, integ, dof, tmp, k1, k2, k3, k4,
                    B, rhs, L, wk, W, piv, stats)
            t_dev = t_next
        done = k + 1
        bad = False
        for i in range(m):
            if not (abs(y[i]) < BLOWUP):
                bad = True
        if bad:
            flag = 1
            break
    if flag == 0:
        tau[n - 1, 0] = tau_m[0]
        tau[n - 1, 1] = tau_m[1]
    return done, flag


@njit(cache=True)
def closed_loop_many(x0, C, FRIC, FRIC_J, EQP, NSUB, ctl, ref_q, ref_qd, plan, NOISE, Sb, Sa,
                     SPb, SPa, u_limit, qd_limit, q_lo, q_hi, div_limit, out_rmse, out_flag,
                     out_maxerr, out_sat):
    """Run ``N`` closed loops that differ in the plant (rows of C, FRIC, EQP, NSUB, NOISE) and
    write per-run RMSE (N, 2) [rad], outcome flag (N,), max |e| (N, 2) [rad] and the fraction of
    ticks with a saturation status (N,).

    Flags: 0 ok, 1 non-finite / blown-up state, 2 diverged (max |e| > ``div_limit`` [rad]),
    3 fault (at some tick the true angle left [q_lo, q_hi] [rad] or the velocity estimate
    exceeded ``qd_limit`` [rad/s]).
    """
    N = C.shape[0]
    n = ref_q.shape[0]
    q_meas = np.empty((n, 2))
    q_true = np.empty((n, 2))
    qd_est = np.empty((n, 2))
    volts = np.empty((n, 2))
    v_fb = np.empty((n, 2))
    v_op = np.empty((n, 2))
    tau = np.empty((n, 2))
    status = np.empty(n, np.int64)
    modes = np.empty((n, max(x0.shape[0] // 2 - 2, 0)))
    for r in range(N):
        done, flag = closed_loop(x0, C[r], FRIC[r], FRIC_J[r], EQP[r], NSUB[r], ctl, ref_q,
                                 ref_qd, plan, NOISE[r], Sb, Sa, SPb, SPa, u_limit, q_meas,
                                 q_true, qd_est, volts, v_fb, v_op, tau, status, modes)
        s0 = 0.0
        s1 = 0.0
        m0 = 0.0
        m1 = 0.0
        nsat = 0
        fault = False
        for k in range(done):
            e0 = ref_q[k, 0] - q_meas[k, 0]
            e1 = ref_q[k, 1] - q_meas[k, 1]
            s0 += e0 * e0
            s1 += e1 * e1
            m0 = max(m0, abs(e0))
            m1 = max(m1, abs(e1))
            if status[k] != 0:
                nsat += 1
            for j in range(2):
                if (q_true[k, j] < q_lo[j] or q_true[k, j] > q_hi[j]
                        or abs(qd_est[k, j]) > qd_limit[j]):
                    fault = True
        out_rmse[r, 0] = math.sqrt(s0 / n) if flag == 0 else np.nan
        out_rmse[r, 1] = math.sqrt(s1 / n) if flag == 0 else np.nan
        out_maxerr[r, 0] = m0
        out_maxerr[r, 1] = m1
        out_sat[r] = nsat / max(done, 1)
        if flag != 0:
            out_flag[r] = 1
        elif m0 > div_limit or m1 > div_limit:
            out_flag[r] = 2
        elif fault:
            out_flag[r] = 3
        else:
            out_flag[r] = 0
