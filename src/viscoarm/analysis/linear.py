"""The linear model of the arm and its amplifier chain about a posture, as python-control
systems (:func:`linearize`), and the simulated arm it describes (:func:`linear_equivalent`).

About a posture ``q`` at rest (zero velocity, zero deflection) the assumed-mode equations of
:mod:`viscoarm.dynamics.flexible` (paper eq. 48-50) linearise to::

    B(z0) dz'' + (D_s + diag(B1, B2, 0..0)) dz' + K dz = S^T G v

with ``z = (theta1, theta2, delta_1..n)`` [rad, m], ``B(z0)`` the mass matrix at the posture,
``K = blockdiag(0, 0, Kphi)`` and ``D_s = blockdiag(0, 0, C1 Kphi)`` the modal stiffness and
(Kelvin-Voigt) damping, ``B1, B2`` the viscous joint friction (paper Table 2), ``S^T`` placing
the two joint torques, and the small-signal gain of the drive chain per DA volt [N m/V]::

    G = diag(buffer_gain * slope * servo_gain * Kt)          (paper section 3.2.3)

where ``slope`` is the mean of the dead zone's two slopes (1 in the shipped presets). The
Coriolis and centrifugal terms are quadratic in the velocities and vanish at rest; a horizontal
arm has no gravity. State order, written once: ``x = (z, z')``; inputs ``v1, v2`` [V]; outputs
the joint angles ``theta1, theta2`` [rad].

What it leaves out (the nonlinear parts of the equipment, section 3.2.4):

- the motor-driver **dead zone** (its band is taken as zero; only its slope is kept);
- **Coulomb friction** (``equipment.coulomb``: its smooth tanh model has a slope of
  ``coulomb / coulomb_velocity`` = 2 N m s/rad at rest, a thousand times the viscous B, which
  describes sticking, not small motion; the linear model keeps the viscous part only);
- **quantisation** of the DA converter and of the encoders, the encoder noise, the DA range and
  the servo amplifier's current limit (saturations).

:func:`linear_equivalent` returns the parameters of the simulated arm with exactly these parts
switched off: the arm the linear model is a small-signal model of (tests compare their step
responses).
"""
from __future__ import annotations

import numpy as np

from ..dynamics.flexible import FlexibleModel
from ..errors import ParameterError, expect
from ..params import Params


def _control():
    """python-control, or a one-line error naming the extra that installs it."""
    try:
        import control
    except ImportError:       # pragma: no cover - the [control] extra is part of [test]
        raise ParameterError("linear analysis: expected python-control to be installed "
                             "(pip install 'viscoarm[control]'), got ImportError") from None
    return control


def small_signal_gain(params: Params) -> np.ndarray:
    """Torque per DA volt of the drive chain about zero [N m/V], (2,):
    ``buffer_gain * slope * servo_gain * Kt`` with ``slope`` the mean of the dead zone's two
    slopes (the dead-zone band, the DA quantisation and the current limit left out)."""
    eq = params.equipment
    slope = 0.5 * (np.asarray(eq.deadzone_slope_right, float)
                   + np.asarray(eq.deadzone_slope_left, float))
    return (np.asarray(eq.buffer_gain, float) * slope * np.asarray(eq.servo_gain, float)
            * np.asarray(eq.Kt, float))


def check_posture(q, params: Params | None = None) -> np.ndarray:
    """``q`` as two finite joint angles [rad], within ``params``' joint limits if given."""
    try:
        q = np.array(q, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        q = np.array([np.nan])
    expect(q.shape == (2,) and bool(np.all(np.isfinite(q))), "q (posture)",
           "two finite joint angles [rad]", q.tolist(), ParameterError)
    if params is not None:
        lo = np.asarray(params.arm.q_min, float)
        hi = np.asarray(params.arm.q_max, float)
        expect(bool(np.all((lo <= q) & (q <= hi))), "q (posture)",
               f"joint angles within the joint limits [{lo[0]:g}, {hi[0]:g}] x "
               f"[{lo[1]:g}, {hi[1]:g}] rad", q.tolist(), ParameterError)
    return q


def state_names(n_modes: int) -> list[str]:
    """Names of the linear model's states in order: angles, deflections, their rates."""
    z = ["theta1", "theta2"] + [f"delta{j + 1}" for j in range(n_modes)]
    return z + [f"{s}_dot" for s in z]


def linear_matrices(params: Params, q, *, n_modes: int | None = None):
    """``(A, B, C, D)`` of the linear model (module docstring) as numpy arrays.

    Parameters
    ----------
    params : Params
    q : array_like (2,)
        Posture (theta1, theta2) [rad], within the joint limits.
    n_modes : int, optional
        Retained modes of link 2 (default ``params.arm.n_modes``).

    Returns
    -------
    A : ndarray (2 dof, 2 dof) [1/s, 1/s^2]
    B : ndarray (2 dof, 2) [rad/(V s^2), m/(V s^2) on the modal rows]
    C : ndarray (2, 2 dof) [-]
    D : ndarray (2, 2) [rad/V], zero
    """
    q = check_posture(q, params)
    model = FlexibleModel(params, n_modes)
    dof = model.dof
    z0 = np.zeros(dof)
    z0[:2] = q
    M = model.mass_matrix(z0)
    Kz = model.stiffness()
    Dz = model.damping()
    Dz[0, 0] += params.arm.B1
    Dz[1, 1] += params.arm.B2
    Minv = np.linalg.inv(M)
    A = np.zeros((2 * dof, 2 * dof))
    A[:dof, dof:] = np.eye(dof)
    A[dof:, :dof] = -Minv @ Kz
    A[dof:, dof:] = -Minv @ Dz
    S = np.zeros((dof, 2))
    S[0, 0] = S[1, 1] = 1.0
    B = np.zeros((2 * dof, 2))
    B[dof:, :] = Minv @ S @ np.diag(small_signal_gain(params))
    C = np.zeros((2, 2 * dof))
    C[0, 0] = C[1, 1] = 1.0
    return A, B, C, np.zeros((2, 2))


def linearize(params: Params, q, *, n_modes: int | None = None, discrete: bool = False):
    """The arm with its amplifier chain linearised about posture ``q`` at rest.

    Parameters
    ----------
    params : Params
        Arm and equipment (the chain's gains).
    q : array_like (2,)
        Posture (theta1, theta2) [rad] within the joint limits; the model holds for small
        motions about it.
    n_modes : int, optional
        Retained modes of link 2 (default ``params.arm.n_modes``; 0 = rigid).
    discrete : bool
        False: the continuous model. True: its zero-order-hold discretisation at
        ``params.sample_time`` (the command held over each tick, the angles sampled at the
        ticks: the plant as the controller sees it, exact for a held command).

    Returns
    -------
    control.StateSpace
        Inputs ``v1, v2`` (DA voltages [V]), outputs ``theta1, theta2`` (joint angles [rad]),
        states ``theta1, theta2, delta1..n, theta1_dot, ...`` [rad, m, rad/s, m/s].
        Leaves out the dead zone, Coulomb friction and quantisation (module docstring).

    Examples
    --------
    >>> from viscoarm.analysis import linearize
    >>> from viscoarm.params import load_params
    >>> sys = linearize(load_params("paper"), (0.5236, 1.5708))
    >>> sys.ninputs, sys.noutputs, sys.nstates          # one retained mode of link 2
    (2, 2, 6)
    >>> linearize(load_params("paper"), (0.5236, 1.5708), discrete=True).dt
    0.01
    """
    ct = _control()
    A, B, C, D = linear_matrices(params, q, n_modes=n_modes)
    n = (A.shape[0] // 2) - 2
    sys = ct.ss(A, B, C, D, inputs=["v1", "v2"], outputs=["theta1", "theta2"],
                states=state_names(n), name="arm")
    if discrete:
        sys = ct.c2d(sys, params.sample_time, method="zoh", name="arm_sampled")
    return sys


def linear_equivalent(params: Params) -> Params:
    """The simulated arm the linear model describes: ``params`` with the dead-zone band, the
    Coulomb friction, the DA and encoder quantisation, the encoder noise and the current limit
    switched off (DA 40 bits, LSB 1.8e-11 V; 2^40 encoder counts per revolution, 5.7e-12 rad;
    current limit 1e6 A). Everything else, the dead zone's slopes included, is kept."""
    return params.replace(**{
        "equipment.deadzone_right": (0.0, 0.0), "equipment.deadzone_left": (0.0, 0.0),
        "equipment.coulomb": (0.0, 0.0), "equipment.da_bits": 40,
        "equipment.encoder_counts": (2**40, 2**40), "equipment.encoder_noise": (0.0, 0.0),
        "equipment.current_limit": (1e6, 1e6)})
