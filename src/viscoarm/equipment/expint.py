"""EXP4: an adaptive exponential Runge-Kutta integrator for the flexible arm (numba).

The stiff part of the assumed-mode arm is the elastic mode with free joints (3.3 kHz with one mode
at EI2 = 359 N m^2), and that part is nearly linear in its modal coordinates. At the start of
every step, in the state ``x_n`` (``z = (theta, delta)``, ``zd``):

1. **Modal frame.** ``H = -B_qq^-1 B_qd`` (2, n) from the mass matrix ``B(z_n)``: when the modes
   deflect by ``delta`` with free joints, the joints turn by ``H delta``. In the coordinates
   ``r = theta - H delta`` (and ``rd = thetad - H deltad``) the mode does not move the joints.
2. **Linear part.** ``A`` (2 + n, 2n): the derivatives of the accelerations along the modal
   directions ``(H e_j, e_j)`` of position and velocity, by forward differences at ``x_n`` (in the
   coordinates of 1: the rows of ``r`` are ``a_theta - H a_delta``). It holds the elastic
   stiffness and damping seen with free joints and everything that is linear in the modal
   coordinates at ``x_n``: Coriolis coupling with the joint velocities, joint friction along the
   mode. The linear subsystem ``y' = M y`` of ``y = (delta, deltad)``, ``M = [[0, I], [A_dd, A_dv]]``
   (2n, 2n), drives ``r'' = C y`` (``C`` the r-rows of ``A``); ``r`` has no linear part.
3. **Exact flow of that subsystem** with a polynomial forcing ``g(s) = sum_k w_k s^k / k!`` on the
   acceleration rows: ``y(s) = y_p(s) + e^{sM} (y(0) - y_p(0))`` with the polynomial particular
   solution ``y_p`` (``a_k = M^-1 ((k + 1) a_{k+1} - p_k)``), and ``r`` integrated in closed form
   through ``C y = C M^-1 (y' - g_y)``. ``e^{sM}``: for one mode the 2x2 damped-oscillator formula
   (``e^{-sigma s} [cos(w s) I + sin(w s)/w (M + sigma I)]``, with ``cosh``/``sinh`` when
   overdamped, a series near critical damping); for more modes Pade (6, 6) with scaling and
   squaring (Golub & Van Loan, Matrix Computations, alg. 11.3.1) on the balanced matrix.
4. **The rest is the remainder** ``N(x) = f(x) - L x``, whose derivative along the modal directions
   vanishes at ``x_n``; it is taken by the exponential Runge-Kutta method ETDRK4-B of Krogstad
   (2005, J Comput Phys 203:72): stages at ``h/2``, ``h/2``, ``h``, each the exact flow of 3
   with the forcing polynomial of the method (classical order 4 for any linear part; with a zero
   linear part it is the classical RK4).
5. **Error control by the defect** of the step's continuous solution ``x(s)`` (the flow of 3 with
   the final forcing polynomial ``p``): ``x'(s) - f(x(s)) = p(s) - N(x(s))``, sampled at
   ``s = 2h/3`` and ``h``, fitted by ``s (k1 + k2 s)`` (it vanishes at 0), integrated by the same
   exact flow from rest: that is the local error (variation of constants). Its joint-velocity components must
   stay below ``tol`` [rad/s] per step (error per step: the controller needs fewer steps for the
   same global error than with error per unit step, measured); the next step is
   ``0.9 e^(-1/4)`` times the last (between 0.2x and 5x; ``e`` the error over ``tol``; the
   estimate is O(h^4) for smooth solutions). A rejected step is retried from the same frame. The defect sees what the remainder does inside
   the step (the smooth Coulomb friction ``tanh(qd / v_c)`` across a velocity reversal, the mode's
   oscillation in the remainder after a torque step); an embedded third-order estimate from the
   stage values did not (measured: it underestimated the local error by 10-3800x at such steps).
   One interior sample costs one evaluation per step; with two (``h/3``, ``2h/3``, a cubic)
   the same accuracy took more evaluations on the default reach (measured).
6. **Friction-band guard.** Two samples cannot see a tanh transition shorter than the step that
   falls between them: a step whose joint velocity touches the band ``|qd| < 4 v_c`` and changes
   there by more than ``v_c`` is rejected whatever its defect (:func:`band_factor`), and the next
   step is planned not to (:func:`band_cap`). Measured: without it, a 0.9 ms step across a link-2
   velocity reversal was accepted at 0.35 tol with a true error of 1.2e-4 rad/s (test
   ``test_a_step_over_the_friction_band_is_not_accepted``); on 52 runs of the study's
   controllers and trajectories the worst link-2 error fell from 2.7e-7 to 5.8e-8 rad, at about
   the same number of evaluations.

Every tick starts at ``h0`` (``1 / omega_max``: a torque step excites the mode, which the first
steps follow) and takes at most ``hmax``. The smooth Coulomb friction is what costs steps:
across a joint velocity reversal the friction changes sign within ``2 v_c / |qdd|`` (tens of
microseconds for the elbow), and every integrator must resolve that.

:func:`exp4_inplace` is the generic kernel (any number of modes >= 1); :func:`exp4_flex1_inplace`
the one-mode kernel in scalar code (the same method, equal to it to rounding; tested).
:func:`exp4_advance` dispatches between them (the simulated arm's compiled backend and the fused
loop use the same kernels, so they agree bit for bit). The plain numpy twin is
:mod:`viscoarm.equipment.expint_reference` (``scipy.linalg.expm``, ``FlexibleModel``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernels import _deriv_into, flex1_accel_f
from .ros2 import BLOWUP, lu_factor, lu_solve

#: forward-difference increments of the modal columns: position [m], velocity [m/s] (scaled by
#: 1 + |value|); the accelerations are nearly linear in the modal coordinates, so the columns are
#: accurate to ~1e-7 relative, and an error there only moves work into the remainder
FD_POSITION = 1e-9
FD_VELOCITY = 1e-7
#: step-size controller: safety factor, largest growth and shrink per step
SAFETY = 0.9
GROWTH = 5.0
SHRINK = 0.2
#: largest number of step attempts within one call (a stuck controller is a failure, not a hang)
MAX_ATTEMPTS = 200000
#: the smooth Coulomb friction's band, |qd| < FRICTION_BAND v_c (tanh(4) = 0.9993), and the
#: largest change of a joint velocity within one step that touches it, in units of v_c: a step
#: that jumps over the band is rejected whatever its defect says (the two defect samples can
#: both fall beside a tanh transition that is shorter than the step: measured, a 0.9 ms step
#: across a link-2 velocity reversal accepted at 0.35 tol with a true error of 1.2e-4 rad/s)
FRICTION_BAND = 4.0
FRICTION_STEP = 1.0


# ----------------------------------------------------------------------------------- helpers
@njit(cache=True)
def mass_matrix_into(z, c, B):
    """B(z) (2 + n, 2 + n) into ``B`` from the packed constants ``c`` (``FlexibleModel.pack()``):
    the mass matrix of :func:`viscoarm.equipment.kernels.accel` (tested against
    ``FlexibleModel.mass_matrix``)."""
    n = int(c[0])
    hub1, J2a, m2L1sq, L1, S2 = c[1], c[2], c[3], c[4], c[5]
    o = 6
    oM = o + 2 * n
    c2 = math.cos(z[1])
    s2 = math.sin(z[1])
    vd = 0.0
    E = 0.0
    for j in range(n):
        vd += c[o + j] * z[2 + j]
        Mdj = 0.0
        for k in range(n):
            Mdj += c[oM + j * n + k] * z[2 + k]
        E += z[2 + j] * Mdj
    a = S2 * c2 - vd * s2
    B[0, 0] = hub1 + J2a + m2L1sq + 2.0 * L1 * a + E
    B[0, 1] = J2a + L1 * a + E
    B[1, 0] = B[0, 1]
    B[1, 1] = J2a + E
    for j in range(n):
        B[0, 2 + j] = L1 * c2 * c[o + j] + c[o + n + j]
        B[2 + j, 0] = B[0, 2 + j]
        B[1, 2 + j] = c[o + n + j]
        B[2 + j, 1] = B[1, 2 + j]
        for k in range(n):
            B[2 + j, 2 + k] = c[oM + j * n + k]


@njit(cache=True)
def expm_pade(A, out):
    """``exp(A)`` of a small square matrix into ``out``: Pade (6, 6) after scaling ``A`` to
    infinity-norm <= 1/2, then squaring (Golub & Van Loan alg. 11.3.1; relative error ~1e-16 of
    the scaled problem). Tested against ``scipy.linalg.expm``."""
    m = A.shape[0]
    nrm = 0.0
    for i in range(m):
        s = 0.0
        for j in range(m):
            s += abs(A[i, j])
        nrm = max(nrm, s)
    sq = 0
    if nrm > 0.5:
        sq = int(math.floor(math.log2(nrm / 0.5))) + 1
    As = A * (1.0 / 2.0 ** sq)
    X = np.eye(m)
    N = np.eye(m)
    D = np.eye(m)
    coef = 1.0
    q = 6
    for k in range(1, q + 1):
        coef = coef * (q - k + 1) / ((2 * q - k + 1) * k)
        X = As @ X
        N += coef * X
        if k % 2 == 0:
            D += coef * X
        else:
            D -= coef * X
    piv = np.empty(m, np.int64)
    lu_factor(D, piv)
    F = np.empty((m, m))
    col = np.empty(m)
    for j in range(m):
        for i in range(m):
            col[i] = N[i, j]
        lu_solve(D, piv, col)
        for i in range(m):
            F[i, j] = col[i]
    for _ in range(sq):
        F = F @ F
    out[:, :] = F


@njit(cache=True, inline="always")
def oscillator_exp(m21, m22, t):
    """``exp(t M)`` of ``M = [[0, 1], [m21, m22]]`` as (e00, e01, e10, e11): the damped
    oscillator ``delta'' = m21 delta + m22 delta'`` in closed form for any damping."""
    sig = -0.5 * m22
    s2 = sig * sig + m21                 # -(damped frequency)^2
    x = s2 * t * t
    if abs(x) < 1e-8:                    # near critical damping: the series of cosh and sinh/s
        C = 1.0 + 0.5 * x
        S = t * (1.0 + x / 6.0)
    elif s2 < 0.0:
        w = math.sqrt(-s2)
        C = math.cos(w * t)
        S = math.sin(w * t) / w
    else:
        w = math.sqrt(s2)
        C = math.cosh(w * t)
        S = math.sinh(w * t) / w
    e = math.exp(-sig * t)
    return e * (C + sig * S), e * S, e * m21 * S, e * (C - sig * S)


@njit(cache=True, inline="always")
def band_factor(wa, wb, fc, vc):
    """Step factor (<= 1) of the friction-band guard for one joint whose velocity goes from
    ``wa`` to ``wb`` [rad/s] within a step: 1 unless the step touches the band
    ``|qd| < FRICTION_BAND vc`` of a joint with Coulomb friction ``fc`` > 0 [N m] and changes the
    velocity by more than ``FRICTION_STEP vc``; then the step's fraction that would not."""
    dw = abs(wb - wa)
    if (fc > 0.0 and min(wa, wb) < FRICTION_BAND * vc and max(wa, wb) > -FRICTION_BAND * vc
            and dw > FRICTION_STEP * vc):
        return FRICTION_STEP * vc / dw
    return 1.0


@njit(cache=True, inline="always")
def rejected_step(h, e, g):
    """The step [s] to retry after rejecting ``h``: shrunk to the guard's fraction ``g``
    (:func:`band_factor`, < 1) when the step jumped over the friction band, else by its error
    ``e`` (in tolerances; not finite: the largest shrink)."""
    if g < 1.0:
        return h * max(SHRINK * SHRINK, SAFETY * g)
    return h * (SHRINK if not math.isfinite(e) else max(SHRINK, SAFETY * e ** (-0.25)))


@njit(cache=True, inline="always")
def band_cap(w, w_prev, h_prev, h_next, fc, vc):
    """The next step [s] capped so that, at the last step's rate of change of the joint velocity
    (``w_prev`` -> ``w`` [rad/s] over ``h_prev`` [s]), it would not be rejected by
    :func:`band_factor`."""
    rate = (w - w_prev) / h_prev
    if fc > 0.0 and rate != 0.0:
        w_end = w + rate * h_next
        if min(w, w_end) < FRICTION_BAND * vc and max(w, w_end) > -FRICTION_BAND * vc:
            return min(h_next, FRICTION_STEP * vc / abs(rate))
    return h_next


# ----------------------------------------------------------------------------------- generic kernel
@njit(cache=True)
def _acc_into(x, tau_m, fric, c, dof, der, B, rhs, L, wk, out):
    """Accelerations zdd (2 + n,) of state ``x`` into ``out`` (friction applied)."""
    _deriv_into(x, tau_m, fric, c, dof, der, B, rhs, L, wk)
    for i in range(dof):
        out[i] = der[dof + i]


@njit(cache=True)
def _flow(xi0, t, W, nW, A, n, dof, om, out):
    """Exact solution at ``t`` [s] of the linear part from ``xi0`` (r-coordinates) with the
    forcing ``sum_k W[k] s^k / k!`` (k < nW) on the acceleration rows, into ``out``: one matrix
    exponential of the system augmented by the polynomial basis ``s^k / k!`` (Pade, any spectrum),
    velocities balanced by ``om`` [rad/s]."""
    m = 2 * dof
    S = m + nW
    Z = np.zeros((S, S))
    for i in range(dof):
        Z[i, dof + i] = om * t
        for j in range(n):
            Z[dof + i, 2 + j] = A[i, j] / om * t
            Z[dof + i, dof + 2 + j] = A[i, n + j] * t
        for k in range(nW):
            Z[dof + i, m + k] = W[k, i] / om * t
    for k in range(1, nW):
        Z[m + k, m + k - 1] = t
    E = np.empty((S, S))
    expm_pade(Z, E)
    for i in range(m):
        s = E[i, m] if nW > 0 else 0.0
        for j in range(m):
            s += E[i, j] * (xi0[j] if j < dof else xi0[j] / om)
        out[i] = s if i < dof else s * om


@njit(cache=True)
def _remainder(xi, tau_m, fric, c, dof, n, H, A, x, der, B, rhs, L, wk, acc, out):
    """N(xi) = f - L xi on the acceleration rows (r-coordinates), (2 + n,) into ``out``; leaves
    the q-coordinates of ``xi`` in ``x`` and its accelerations in ``acc``."""
    for i in range(2 * dof):
        x[i] = xi[i]
    for i in range(2):
        for j in range(n):
            x[i] += H[i, j] * xi[2 + j]
            x[dof + i] += H[i, j] * xi[dof + 2 + j]
    _acc_into(x, tau_m, fric, c, dof, der, B, rhs, L, wk, acc)
    _remainder_of(acc, xi, dof, n, H, A, out)


@njit(cache=True)
def _remainder_of(acc, xi, dof, n, H, A, out):
    """N = f - L xi on the acceleration rows from the accelerations ``acc`` (q-coordinates) at
    ``xi`` (r-coordinates): the r-rows ``a_theta - H a_delta``, less the linear part."""
    for i in range(2):
        s = acc[i]
        for j in range(n):
            s -= H[i, j] * acc[2 + j]
        out[i] = s
    for i in range(n):
        out[2 + i] = acc[2 + i]
    for i in range(dof):
        s = out[i]
        for j in range(n):
            s -= A[i, j] * xi[2 + j] + A[i, n + j] * xi[dof + 2 + j]
        out[i] = s


@njit(cache=True)
def exp4_inplace(y, tau_m, fric, c, span, tol, hmax, h0, stats):
    """Advance ``y`` (2 (2 + n),) in place by ``span`` [s] under the held motor torque ``tau_m``
    (2,) [N m] with EXP4 (module docstring), any number of modes n >= 1.

    ``tol`` [rad/s]: largest local joint-velocity error of a step; ``hmax``, ``h0`` [s]: largest
    and first step; ``stats`` (2,): attempts and accepted steps are added to it. Returns False
    (stopped) when a state component leaves |x| < 1e6 or the controller cannot find a step.
    """
    m = y.shape[0]
    dof = m // 2
    n = dof - 2
    ny = 2 * n
    der = np.empty(m)
    B = np.zeros((dof, dof))
    L = np.zeros((dof, dof))
    rhs = np.zeros(dof)
    wk = np.zeros(dof)
    Bm = np.zeros((dof, dof))
    H = np.zeros((2, n))
    A = np.zeros((dof, ny))
    x = np.empty(m)
    xp = np.empty(m)
    acc = np.empty(dof)
    acc0 = np.empty(dof)
    accp = np.empty(dof)
    acc1 = np.empty(dof)
    xi0 = np.empty(m)
    xis = np.empty(m)
    xi1 = np.empty(m)
    x1 = np.empty(m)
    zero = np.zeros(m)
    Nx = np.empty(dof)
    Na = np.empty(dof)
    Nb = np.empty(dof)
    Nc = np.empty(dof)
    N5 = np.empty(dof)
    Nd = np.empty(dof)
    W = np.zeros((4, dof))
    Wd = np.zeros((4, dof))
    err = np.empty(m)
    t = 0.0
    h = min(h0, hmax, span)
    attempts = 0
    _acc_into(y, tau_m, fric, c, dof, der, B, rhs, L, wk, acc0)
    while t < span:
        # ---- modal frame at y ----
        mass_matrix_into(y, c, Bm)
        det = Bm[0, 0] * Bm[1, 1] - Bm[0, 1] * Bm[1, 0]
        for j in range(n):
            H[0, j] = -(Bm[1, 1] * Bm[0, 2 + j] - Bm[0, 1] * Bm[1, 2 + j]) / det
            H[1, j] = -(Bm[0, 0] * Bm[1, 2 + j] - Bm[1, 0] * Bm[0, 2 + j]) / det
        for j in range(n):
            for kind in range(2):
                for i in range(m):
                    xp[i] = y[i]
                if kind == 0:
                    d = FD_POSITION * (1.0 + abs(y[2 + j]))
                    xp[2 + j] += d
                    xp[0] += H[0, j] * d
                    xp[1] += H[1, j] * d
                else:
                    d = FD_VELOCITY * (1.0 + abs(y[dof + 2 + j]))
                    xp[dof + 2 + j] += d
                    xp[dof] += H[0, j] * d
                    xp[dof + 1] += H[1, j] * d
                _acc_into(xp, tau_m, fric, c, dof, der, B, rhs, L, wk, accp)
                col = j + kind * n
                for i in range(dof):
                    A[i, col] = (accp[i] - acc0[i]) / d
        for col in range(ny):                # rows of r: a_theta - H a_delta
            a0 = A[0, col]
            a1 = A[1, col]
            for j in range(n):
                a0 -= H[0, j] * A[2 + j, col]
                a1 -= H[1, j] * A[2 + j, col]
            A[0, col] = a0
            A[1, col] = a1
        om2 = 0.0                            # balancing scale: the modal frequencies
        for j in range(n):
            om2 = max(om2, abs(A[2 + j, j]))
        om = math.sqrt(om2) if om2 > 0.0 else 1.0
        for i in range(m):                   # y in r-coordinates, and N there
            xi0[i] = y[i]
        for i in range(2):
            for j in range(n):
                xi0[i] -= H[i, j] * y[2 + j]
                xi0[dof + i] -= H[i, j] * y[dof + 2 + j]
        _remainder_of(acc0, xi0, dof, n, H, A, Nx)    # at the frame: acc0 is known
        # ---- attempts from this frame ----
        while True:
            attempts += 1
            if attempts > MAX_ATTEMPTS:
                return False
            last = t + 1.1 * h >= span
            if last:
                h = span - t
            stats[0] += 1
            for k in range(4):
                for i in range(dof):
                    W[k, i] = 0.0
            for i in range(dof):
                W[0, i] = Nx[i]
            _flow(xi0, 0.5 * h, W, 1, A, n, dof, om, xis)
            _remainder(xis, tau_m, fric, c, dof, n, H, A, x, der, B, rhs, L, wk, acc, Na)
            for i in range(dof):
                W[1, i] = 4.0 * (Na[i] - Nx[i]) / h
            _flow(xi0, 0.5 * h, W, 2, A, n, dof, om, xis)
            _remainder(xis, tau_m, fric, c, dof, n, H, A, x, der, B, rhs, L, wk, acc, Nb)
            for i in range(dof):
                W[1, i] = 2.0 * (Nb[i] - Nx[i]) / h
            _flow(xi0, h, W, 2, A, n, dof, om, xis)
            _remainder(xis, tau_m, fric, c, dof, n, H, A, x, der, B, rhs, L, wk, acc, Nc)
            for i in range(dof):
                W[1, i] = (-3.0 * Nx[i] + 2.0 * Na[i] + 2.0 * Nb[i] - Nc[i]) / h
                W[2, i] = 4.0 * (Nx[i] - Na[i] - Nb[i] + Nc[i]) / (h * h)
            _flow(xi0, h, W, 3, A, n, dof, om, xi1)
            _remainder(xi1, tau_m, fric, c, dof, n, H, A, x, der, B, rhs, L, wk, acc, N5)
            for i in range(m):
                x1[i] = x[i]
            for i in range(dof):
                acc1[i] = acc[i]
            # ---- defect p(s) - N(x(s)) at 2h/3 (and h: Nc - N5), its flow from rest ----
            sq = 2.0 * h / 3.0
            _flow(xi0, sq, W, 3, A, n, dof, om, xis)
            _remainder(xis, tau_m, fric, c, dof, n, H, A, x, der, B, rhs, L, wk, acc, Nd)
            for i in range(dof):             # defect = s (k1 + k2 s) through both samples
                uq = (W[0, i] + W[1, i] * sq + 0.5 * W[2, i] * sq * sq - Nd[i]) / sq
                uh = (Nc[i] - N5[i]) / h
                k2 = (uh - uq) / (h - sq)
                Wd[0, i] = 0.0
                Wd[1, i] = uq - k2 * sq
                Wd[2, i] = 2.0 * k2
                Wd[3, i] = 0.0
            _flow(zero, h, Wd, 4, A, n, dof, om, err)
            e = 0.0
            for i in range(2):
                ev = err[dof + i]
                for j in range(n):
                    ev += H[i, j] * err[dof + 2 + j]
                e = max(e, abs(ev))
            e = e / tol
            g = min(band_factor(y[dof], x1[dof], fric[2], fric[4]),
                    band_factor(y[dof + 1], x1[dof + 1], fric[3], fric[4]))
            if g < 1.0 or not (e <= 1.0):
                h = rejected_step(h, e, g)
                if h < 1e-12 * span:
                    return False
                continue
            w0 = y[dof]
            w1 = y[dof + 1]
            for i in range(m):
                y[i] = x1[i]
            for i in range(dof):
                acc0[i] = acc1[i]
            stats[1] += 1
            t = span if last else t + h
            fac = GROWTH if e == 0.0 else min(GROWTH, max(SHRINK, SAFETY * e ** (-0.25)))
            hn = min(h * fac, hmax)
            hn = band_cap(y[dof], w0, h, hn, fric[2], fric[4])
            h = band_cap(y[dof + 1], w1, h, hn, fric[3], fric[4])
            break
        for i in range(m):
            if not abs(y[i]) < BLOWUP:
                return False
    return True



# ----------------------------------------------------------------------------------- one mode
@njit(cache=True, inline="always")
def _flow1(r0, r1, d0, rd0, rd1, dd0, t, m21, m22, t_taylor, cp0, cv0, cp1, cv1,
           e00, e01, e10, e11, a0_, a1_, ad_, b0_, b1_, bd_, c0_, c1_, cd_, f0_, f1_, fd_):
    """:func:`_flow` for one mode in scalars: the exact linear flow from (r0, r1, d0, rd0, rd1,
    dd0) over ``t`` [s] with the forcing (a_ + b_ s + c_ s^2/2 + f_ s^3/6) on the rows (r0, r1,
    delta). ``M = [[0, 1], [m21, m22]]``, ``C = [[cp0, cv0], [cp1, cv1]]``, ``E = exp(t M)``
    (:func:`oscillator_exp`; used in the particular branch only). (At most 30 arguments: more
    are passed as ``*args``, which numba cannot inline.)

    Two evaluations of the same solution, each where it is well conditioned: for
    ``t >= t_taylor`` [s] (``min(0.2 / mus, 20 / nu)``, ``mus`` the slower eigenvalue's modulus,
    ``nu`` the scale of M) the polynomial particular solution plus ``E``, ``r`` through
    ``C M^-1``; below, the Taylor series of
    the solution in ``t`` (the particular solution would cancel there: it is O(1/mus) against a
    response O(t))."""
    t2 = t * t
    t3 = t2 * t
    t4 = t3 * t
    t5 = t4 * t
    q10 = a0_ * t + b0_ * t2 / 2.0 + c0_ * t3 / 6.0 + f0_ * t4 / 24.0
    q11 = a1_ * t + b1_ * t2 / 2.0 + c1_ * t3 / 6.0 + f1_ * t4 / 24.0
    q20 = a0_ * t2 / 2.0 + b0_ * t3 / 6.0 + c0_ * t4 / 24.0 + f0_ * t5 / 120.0
    q21 = a1_ * t2 / 2.0 + b1_ * t3 / 6.0 + c1_ * t4 / 24.0 + f1_ * t5 / 120.0
    if t < t_taylor:
        # Taylor: y^(j+1) = M y^(j) + g_j; y = sum y^(j) t^j/j!, and its first two integrals
        u = d0
        v = dd0
        yd = 0.0
        yv = 0.0
        z0d = 0.0
        z0v = 0.0
        z1d = 0.0
        z1v = 0.0
        g0 = 1.0
        g1 = t
        g2 = 0.5 * t2
        for j in range(80):
            yd += u * g0
            yv += v * g0
            z0d += u * g1
            z0v += v * g1
            z1d += u * g2
            z1v += v * g2
            fj = ad_ if j == 0 else (bd_ if j == 1 else (cd_ if j == 2 else (fd_ if j == 3
                                                                            else 0.0)))
            u, v = v, m21 * u + m22 * v + fj
            g0 *= t / (j + 1)
            g1 *= t / (j + 2)
            g2 *= t / (j + 3)
            if j >= 4 and abs(u) * g0 <= 1e-17 * abs(yd) + 1e-300 \
                    and abs(v) * g0 <= 1e-17 * abs(yv) + 1e-300:
                break
        return (r0 + rd0 * t + cp0 * z1d + cv0 * z1v + q20,
                r1 + rd1 * t + cp1 * z1d + cv1 * z1v + q21,
                yd,
                rd0 + cp0 * z0d + cv0 * z0v + q10,
                rd1 + cp1 * z0d + cv1 * z0v + q11,
                yv)
    # particular solution of the delta subsystem, a_k for s^k (k = 3 .. 0); M^-1 = [[i00, i01],
    # [1, 0]]
    i00 = -m22 / m21
    i01 = 1.0 / m21
    p30 = -i01 * fd_ / 6.0
    p20 = 3.0 * i00 * p30 - i01 * 0.5 * cd_
    p21 = 3.0 * p30
    p10 = 2.0 * i00 * p20 + i01 * (2.0 * p21 - bd_)
    p11 = 2.0 * p20
    p00 = i00 * p10 + i01 * (p11 - ad_)
    p01 = p10
    yd = p00 + p10 * t + p20 * t2 + p30 * t3
    yv = p01 + p11 * t + p21 * t2
    u0 = d0 - p00
    u1 = dd0 - p01
    yd += e00 * u0 + e01 * u1
    yv += e10 * u0 + e11 * u1
    g1 = ad_ * t + bd_ * t2 / 2.0 + cd_ * t3 / 6.0 + fd_ * t4 / 24.0
    g2 = ad_ * t2 / 2.0 + bd_ * t3 / 6.0 + cd_ * t4 / 24.0 + fd_ * t5 / 120.0
    dy0 = yd - d0
    dy1 = yv - dd0 - g1
    iy0 = i00 * dy0 + i01 * dy1 - d0 * t         # integral of y, minus y0 t and G2
    iy1 = dy0 - dd0 * t - g2
    cm00 = cp0 * i00 + cv0
    cm01 = cp0 * i01
    cm10 = cp1 * i00 + cv1
    cm11 = cp1 * i01
    return (r0 + rd0 * t + cm00 * iy0 + cm01 * iy1 + q20,
            r1 + rd1 * t + cm10 * iy0 + cm11 * iy1 + q21,
            yd,
            rd0 + cm00 * dy0 + cm01 * dy1 + q10,
            rd1 + cm10 * dy0 + cm11 * dy1 + q11,
            yv)


@njit(cache=True, inline="always")
def _remainder1(r1, dl, rd0, rd1, dd, T0, T1, fr, c, H0, H1, cp0, cp1, cv0, cv1, m21, m22):
    """One-mode remainder N (r0, r1, delta rows) at (r, delta, rd, deltad), and the
    accelerations (theta1dd, theta2dd, deltadd) there."""
    b0, b1, b2 = flex1_accel_f(r1 + H1 * dl, dl, rd0 + H0 * dd, rd1 + H1 * dd, dd, T0, T1, fr, c)
    return (b0 - H0 * b2 - cp0 * dl - cv0 * dd, b1 - H1 * b2 - cp1 * dl - cv1 * dd,
            b2 - m21 * dl - m22 * dd, b0, b1, b2)


@njit(cache=True, inline="always")
def _product(a00, a01, a10, a11, b00, b01, b10, b11):
    """The product [[a00, a01], [a10, a11]] [[b00, b01], [b10, b11]]: exp((s + u) M) from
    exp(s M) and exp(u M)."""
    return (a00 * b00 + a01 * b10, a00 * b01 + a01 * b11, a10 * b00 + a11 * b10,
            a10 * b01 + a11 * b11)


@njit(cache=True, inline="always")
def _square(e00, e01, e10, e11):
    """The square of [[e00, e01], [e10, e11]]: exp(2 s M) from exp(s M)."""
    return _product(e00, e01, e10, e11, e00, e01, e10, e11)


@njit(cache=True)
def exp4_flex1_inplace(y, tau_m, fric, c, span, tol, hmax, h0, stats):
    """:func:`exp4_inplace` for the one-mode arm (dof 3) in scalar code: the same method, the
    same controller, equal to it up to rounding (tested); the linear flow by :func:`_flow1`."""
    T0, T1 = tau_m[0], tau_m[1]
    hub1, J2a, m2L1sq, L1, S2 = c[1], c[2], c[3], c[4], c[5]
    cv, cw, cM = c[6], c[7], c[8]
    x0, x1, x2, x3, x4, x5 = y[0], y[1], y[2], y[3], y[4], y[5]
    a0, a1, a2 = flex1_accel_f(x1, x2, x3, x4, x5, T0, T1, fric, c)
    t = 0.0
    h = min(h0, hmax, span)
    attempts = 0
    while t < span:
        # ---- modal frame ----
        c2 = math.cos(x1)
        s2 = math.sin(x1)
        aa = S2 * c2 - cv * x2 * s2
        E = x2 * cM * x2
        b00 = hub1 + J2a + m2L1sq + 2.0 * L1 * aa + E
        b01 = J2a + L1 * aa + E
        b11 = J2a + E
        b02 = L1 * c2 * cv + cw
        b12 = cw
        det = b00 * b11 - b01 * b01
        H0 = -(b11 * b02 - b01 * b12) / det
        H1 = -(b00 * b12 - b01 * b02) / det
        d = FD_POSITION * (1.0 + abs(x2))
        q0, q1, q2 = flex1_accel_f(x1 + H1 * d, x2 + d, x3, x4, x5, T0, T1, fric, c)
        p0 = (q0 - a0) / d
        p1 = (q1 - a1) / d
        p2 = (q2 - a2) / d
        d = FD_VELOCITY * (1.0 + abs(x5))
        q0, q1, q2 = flex1_accel_f(x1, x2, x3 + H0 * d, x4 + H1 * d, x5 + d, T0, T1, fric, c)
        v0 = (q0 - a0) / d
        v1 = (q1 - a1) / d
        v2 = (q2 - a2) / d
        cp0 = p0 - H0 * p2
        cp1 = p1 - H1 * p2
        cv0 = v0 - H0 * v2
        cv1 = v1 - H1 * v2
        m21 = p2
        m22 = v2
        sig = -0.5 * m22                 # the slower eigenvalue of M and the scale of M
        disc = sig * sig + m21
        mus = math.sqrt(-m21) if disc < 0.0 else abs(m21) / (abs(sig) + math.sqrt(disc))
        nu = max(math.sqrt(abs(m21)), abs(m22))
        tt = min(0.2 / mus, 20.0 / nu)       # below: the Taylor branch of _flow1
        r0 = x0 - H0 * x2
        r1 = x1 - H1 * x2
        rd0 = x3 - H0 * x5
        rd1 = x4 - H1 * x5
        n0 = a0 - H0 * a2 - cp0 * x2 - cv0 * x5
        n1 = a1 - H1 * a2 - cp1 * x2 - cv1 * x5
        nd = a2 - m21 * x2 - m22 * x5
        # ---- attempts from this frame ----
        while True:
            attempts += 1
            if attempts > MAX_ATTEMPTS:
                return False
            last = t + 1.1 * h >= span
            if last:
                h = span - t
            stats[0] += 1
            # exp(s M) at s = h/6 (closed form), then h/3 (squared), h/2 (times h/6), h and
            # 2h/3 (squared): one set of transcendental functions per attempt
            k00, k01, k10, k11 = oscillator_exp(m21, m22, h / 6.0)
            g00, g01, g10, g11 = _square(k00, k01, k10, k11)
            h00, h01, h10, h11 = _product(g00, g01, g10, g11, k00, k01, k10, k11)
            f00, f01, f10, f11 = _square(h00, h01, h10, h11)
            j00, j01, j10, j11 = _square(g00, g01, g10, g11)
            # stage a: W = (Nx)
            s0, s1, s2_, s3, s4, s5 = _flow1(r0, r1, x2, rd0, rd1, x5, 0.5 * h, m21, m22, tt,
                                            cp0, cv0, cp1, cv1, h00, h01, h10, h11, n0, n1, nd,
                                            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            na0, na1, nad, _, _, _ = _remainder1(s1, s2_, s3, s4, s5, T0, T1, fric, c, H0, H1,
                                                 cp0, cp1, cv0, cv1, m21, m22)
            # stage b: W = (Nx, 4 (Na - Nx) / h)
            s0, s1, s2_, s3, s4, s5 = _flow1(r0, r1, x2, rd0, rd1, x5, 0.5 * h, m21, m22, tt,
                                            cp0, cv0, cp1, cv1, h00, h01, h10, h11, n0, n1, nd,
                                            4.0 * (na0 - n0) / h, 4.0 * (na1 - n1) / h,
                                            4.0 * (nad - nd) / h, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            nb0, nb1, nbd, _, _, _ = _remainder1(s1, s2_, s3, s4, s5, T0, T1, fric, c, H0, H1,
                                                 cp0, cp1, cv0, cv1, m21, m22)
            # stage c: W = (Nx, 2 (Nb - Nx) / h)
            s0, s1, s2_, s3, s4, s5 = _flow1(r0, r1, x2, rd0, rd1, x5, h, m21, m22, tt,
                                            cp0, cv0, cp1, cv1, f00, f01, f10, f11, n0, n1, nd,
                                            2.0 * (nb0 - n0) / h, 2.0 * (nb1 - n1) / h,
                                            2.0 * (nbd - nd) / h, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            nc0, nc1, ncd, _, _, _ = _remainder1(s1, s2_, s3, s4, s5, T0, T1, fric, c, H0, H1,
                                                 cp0, cp1, cv0, cv1, m21, m22)
            # the step: W = (Nx, w2, w3)
            w20 = (-3.0 * n0 + 2.0 * na0 + 2.0 * nb0 - nc0) / h
            w21 = (-3.0 * n1 + 2.0 * na1 + 2.0 * nb1 - nc1) / h
            w2d = (-3.0 * nd + 2.0 * nad + 2.0 * nbd - ncd) / h
            w30 = 4.0 * (n0 - na0 - nb0 + nc0) / (h * h)
            w31 = 4.0 * (n1 - na1 - nb1 + nc1) / (h * h)
            w3d = 4.0 * (nd - nad - nbd + ncd) / (h * h)
            z0, z1, z2, z3, z4, z5 = _flow1(r0, r1, x2, rd0, rd1, x5, h, m21, m22, tt,
                                            cp0, cv0, cp1, cv1, f00, f01, f10, f11, n0, n1, nd,
                                            w20, w21, w2d, w30, w31, w3d, 0.0, 0.0, 0.0)
            n50, n51, n5d, b0, b1, b2 = _remainder1(z1, z2, z3, z4, z5, T0, T1, fric, c, H0, H1,
                                                    cp0, cp1, cv0, cv1, m21, m22)
            # ---- defect at 2h/3 and h; s (k1 + k2 s) through them; its flow from rest ----
            sq = 2.0 * h / 3.0
            s0, s1, s2_, s3, s4, s5 = _flow1(r0, r1, x2, rd0, rd1, x5, sq, m21, m22, tt,
                                            cp0, cv0, cp1, cv1, j00, j01, j10, j11, n0, n1, nd,
                                            w20, w21, w2d, w30, w31, w3d, 0.0, 0.0, 0.0)
            e0, e1, ed, _, _, _ = _remainder1(s1, s2_, s3, s4, s5, T0, T1, fric, c, H0, H1,
                                              cp0, cp1, cv0, cv1, m21, m22)
            u0 = (n0 + w20 * sq + 0.5 * w30 * sq * sq - e0) / sq
            u1 = (n1 + w21 * sq + 0.5 * w31 * sq * sq - e1) / sq
            ud = (nd + w2d * sq + 0.5 * w3d * sq * sq - ed) / sq
            k20 = ((nc0 - n50) / h - u0) / (h - sq)
            k21 = ((nc1 - n51) / h - u1) / (h - sq)
            k2d = ((ncd - n5d) / h - ud) / (h - sq)
            s0, s1, s2_, s3, s4, s5 = _flow1(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, h, m21, m22, tt,
                                            cp0, cv0, cp1, cv1, f00, f01, f10, f11, 0.0, 0.0, 0.0,
                                            u0 - k20 * sq, u1 - k21 * sq, ud - k2d * sq,
                                            2.0 * k20, 2.0 * k21, 2.0 * k2d, 0.0, 0.0, 0.0)
            e = max(abs(s3 + H0 * s5), abs(s4 + H1 * s5)) / tol
            we0 = z3 + H0 * z5
            we1 = z4 + H1 * z5
            g = min(band_factor(x3, we0, fric[2], fric[4]), band_factor(x4, we1, fric[3], fric[4]))
            if g < 1.0 or not (e <= 1.0):
                h = rejected_step(h, e, g)
                if h < 1e-12 * span:
                    return False
                continue
            w0 = x3
            w1 = x4
            x0 = z0 + H0 * z2
            x1 = z1 + H1 * z2
            x2 = z2
            x3 = we0
            x4 = we1
            x5 = z5
            a0, a1, a2 = b0, b1, b2
            stats[1] += 1
            t = span if last else t + h
            fac = GROWTH if e == 0.0 else min(GROWTH, max(SHRINK, SAFETY * e ** (-0.25)))
            hn = min(h * fac, hmax)
            hn = band_cap(x3, w0, h, hn, fric[2], fric[4])
            h = band_cap(x4, w1, h, hn, fric[3], fric[4])
            break
        if not (abs(x0) < BLOWUP and abs(x1) < BLOWUP and abs(x2) < BLOWUP
                and abs(x3) < BLOWUP and abs(x4) < BLOWUP and abs(x5) < BLOWUP):
            break
    y[0] = x0
    y[1] = x1
    y[2] = x2
    y[3] = x3
    y[4] = x4
    y[5] = x5
    return (abs(x0) < BLOWUP and abs(x1) < BLOWUP and abs(x2) < BLOWUP
            and abs(x3) < BLOWUP and abs(x4) < BLOWUP and abs(x5) < BLOWUP)


@njit(cache=True)
def exp4_advance(x, tau_m, fric, c, span, tol, hmax, h0):
    """Allocating wrapper (the simulated arm, tests): ``(new state, ok, attempts, accepted)``
    after ``span`` [s] of EXP4 from ``x``; the one-mode arm takes the scalar kernel."""
    y = x.copy()
    stats = np.zeros(2)
    if y.shape[0] == 6:
        ok = exp4_flex1_inplace(y, tau_m, fric, c, span, tol, hmax, h0, stats)
    else:
        ok = exp4_inplace(y, tau_m, fric, c, span, tol, hmax, h0, stats)
    return y, ok, int(stats[0]), int(stats[1])
