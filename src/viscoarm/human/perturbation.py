"""Simulated perturbation experiment on a human-arm-sized two-link model.

The model (the "subject"): a two-link arm in the horizontal plane with the entry's segment data,
holding a posture ``q0`` with joint stiffness ``R`` and viscosity ``D`` (full nonlinear rigid
dynamics, :mod:`viscoarm.dynamics.rigid` formulas)::

    M(q) qdd + c(q, qd) = dtau - R (q - q0) - D qd.

A manipulandum applies small random torque pulses ``dtau`` (zero-order held at the sample rate,
random onset, duration and direction; :class:`PerturbationDesign`), and noisy sensors record the
deviations (:class:`SensorNoise`): angle, velocity, acceleration (e.g. encoders, tachometers,
accelerometers) and torque (force sensor). Every random number comes from
``numpy.random.default_rng(seed)``. The result is a :class:`~viscoarm.human.logfile.PerturbationLog`
whose sidecar holds the inertia ``M(q0)``, the posture, the true R and D and the noise levels.

The estimators fit the *linearised* model ``dtau = M(q0) dqdd + D dqd + R dq``; the
simulation keeps the nonlinear terms (``M(q)`` varying with the elbow angle, Coriolis and
centrifugal torques), so the estimates carry a small model error as real data would.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ParameterError
from .library import Viscoelasticity, load_viscoelasticity
from .logfile import PerturbationLog
from .segments import ArmSegments, human_mass_matrix


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of white Gaussian sensor noise (all assumed: the order of a research
    manipulandum with high-resolution encoders, a tachometer/accelerometer and a 6-axis force
    sensor mapped to joint torques).

    Attributes
    ----------
    q : float
        Angle noise [rad] (assumed 1e-4).
    qd : float
        Angular velocity noise [rad/s] (assumed 2e-3).
    qdd : float
        Angular acceleration noise [rad/s^2] (assumed 0.05).
    tau : float
        Joint torque noise [N m] (assumed 0.02).
    """

    q: float = 1e-4
    qd: float = 2e-3
    qdd: float = 0.05
    tau: float = 0.02


@dataclass(frozen=True)
class PerturbationDesign:
    """Timing and size of the torque pulses (all assumed).

    Attributes
    ----------
    duration : float
        Length of the experiment [s] (assumed 8).
    sample_time : float
        Sensor sampling time [s] (assumed 0.002, 500 Hz).
    substeps : int
        RK4 steps per sample (2: a 1 ms step, 100x shorter than the arm's fastest period).
    pulse_torque : tuple of float
        Peak pulse torque per joint (shoulder, elbow) [N m]; each pulse draws a uniform
        amplitude in [-peak, peak] per joint (assumed 2.0, 1.0: about 0.01-0.05 rad excursions).
    pulse_duration : tuple of float
        (min, max) pulse duration [s] (assumed 0.02-0.08).
    pulse_gap : tuple of float
        (min, max) time between pulse onsets [s] (assumed 0.15-0.35).
    """

    duration: float = 8.0
    sample_time: float = 0.002
    substeps: int = 2
    pulse_torque: tuple = (2.0, 1.0)
    pulse_duration: tuple = (0.02, 0.08)
    pulse_gap: tuple = (0.15, 0.35)


def pulse_train(design: PerturbationDesign, rng: np.random.Generator) -> np.ndarray:
    """Random torque pulses sampled on the sensor grid, shape (n, 2) [N m] (first 0.1 s at rest)."""
    dt = design.sample_time
    n = int(round(design.duration / dt))
    tau = np.zeros((n, 2))
    t = 0.1
    peak = np.asarray(design.pulse_torque, dtype=float)
    while t < design.duration:
        dur = rng.uniform(*design.pulse_duration)
        k0, k1 = int(round(t / dt)), int(round((t + dur) / dt))
        tau[k0:min(k1, n)] = rng.uniform(-1.0, 1.0, 2) * peak
        t += rng.uniform(*design.pulse_gap)
    return tau


def arm_accel(q1, q2, qd1, qd2, tau1, tau2, seg: ArmSegments):
    """Joint accelerations of the two-link arm, scalar floats (fast inner loop).

    ``M(q) qdd + c(q, qd) = tau`` with the constants of :class:`ArmSegments`; checked against
    :func:`viscoarm.dynamics.forward_dynamics` in the tests.

    Parameters
    ----------
    q1, q2 : float
        Angles [rad] (q1 does not enter: no gravity in the plane).
    qd1, qd2 : float
        Velocities [rad/s].
    tau1, tau2 : float
        Net joint torques [N m].

    Returns
    -------
    (float, float)
        qdd [rad/s^2].
    """
    c2, s2 = math.cos(q2), math.sin(q2)
    j2 = seg.J2_axis
    h = seg.L1 * seg.S2
    m11 = seg.hub1 + j2 + seg.m2_total * seg.L1**2 + 2.0 * h * c2
    m12 = j2 + h * c2
    b1 = tau1 + h * s2 * (2.0 * qd1 * qd2 + qd2 * qd2)
    b2 = tau2 - h * s2 * qd1 * qd1
    det = m11 * j2 - m12 * m12
    return (j2 * b1 - m12 * b2) / det, (m11 * b2 - m12 * b1) / det


def simulate_perturbation(ve: Viscoelasticity | str | None = None, *, seed: int = 0,
                          design: PerturbationDesign = PerturbationDesign(),
                          noise: SensorNoise = SensorNoise(), R=None, D=None,
                          posture=None, segments: ArmSegments | None = None) -> PerturbationLog:
    """Run the simulated perturbation experiment (module docstring).

    Parameters
    ----------
    ve : Viscoelasticity or str, optional
        Entry giving the true R, D, posture and segment data (default ``"shadmehr1994"``).
    seed : int
        Seed of every random number (pulses and sensor noise).
    design : PerturbationDesign
    noise : SensorNoise
    R, D : array_like, shape (2, 2), optional
        Override the entry's stiffness [N m/rad] / viscosity [N m s/rad].
    posture : array_like, shape (2,), optional
        Override the entry's posture [rad].
    segments : ArmSegments, optional
        Override the entry's segment data.

    Returns
    -------
    PerturbationLog
        Noisy deviations; ``inertia`` is ``M(q0)`` of the model; ``meta["truth"]`` holds the true
        R and D, ``meta["noise"]`` the noise levels.
    """
    if ve is None or isinstance(ve, str):
        ve = load_viscoelasticity(ve or "shadmehr1994")
    seg = segments if segments is not None else ve.arm
    if seg is None:
        raise ParameterError(f"{ve.name}: segments: expected segment data for the simulated arm, "
                             "got none")
    q0 = np.asarray(ve.posture if posture is None else posture, dtype=float)
    if q0.shape != (2,) or not np.all(np.isfinite(q0)):
        raise ParameterError(f"posture: expected 2 finite angles [rad], got {q0!r}")
    Rt = np.asarray(ve.R if R is None else R, dtype=float)
    Dt = np.asarray(ve.D if D is None else D, dtype=float)
    if design.sample_time <= 0 or design.duration <= 10 * design.sample_time or design.substeps < 1:
        raise ParameterError(f"design: expected sample_time > 0, duration > 10 samples and "
                             f"substeps >= 1, got {design!r}")
    rng = np.random.default_rng(seed)
    tau_p = pulse_train(design, rng)
    n = len(tau_p)
    h = design.sample_time / design.substeps
    r11, r12, r21, r22 = (float(v) for v in Rt.reshape(-1))
    d11, d12, d21, d22 = (float(v) for v in Dt.reshape(-1))
    a1, a2 = float(q0[0]), float(q0[1])

    def f(x, u1, u2):
        e1, e2, v1, v2 = x
        t1 = u1 - r11 * e1 - r12 * e2 - d11 * v1 - d12 * v2
        t2 = u2 - r21 * e1 - r22 * e2 - d21 * v1 - d22 * v2
        acc = arm_accel(a1 + e1, a2 + e2, v1, v2, t1, t2, seg)
        return (v1, v2, acc[0], acc[1])

    out = np.empty((n, 6))              # dq1 dq2 dqd1 dqd2 dqdd1 dqdd2 (true)
    x = (0.0, 0.0, 0.0, 0.0)
    for k in range(n):
        u1, u2 = float(tau_p[k, 0]), float(tau_p[k, 1])
        k1 = f(x, u1, u2)
        out[k] = (x[0], x[1], x[2], x[3], k1[2], k1[3])
        for s in range(design.substeps):
            if s:
                k1 = f(x, u1, u2)
            k2 = f(tuple(xi + 0.5 * h * ki for xi, ki in zip(x, k1)), u1, u2)
            k3 = f(tuple(xi + 0.5 * h * ki for xi, ki in zip(x, k2)), u1, u2)
            k4 = f(tuple(xi + h * ki for xi, ki in zip(x, k3)), u1, u2)
            x = tuple(xi + h / 6.0 * (a + 2 * b + 2 * c + d)
                      for xi, a, b, c, d in zip(x, k1, k2, k3, k4))
    sig = np.repeat([noise.q, noise.qd, noise.qdd], 2)
    meas = out + rng.standard_normal(out.shape) * sig
    dtau = tau_p + rng.standard_normal(tau_p.shape) * noise.tau
    t = np.arange(n) * design.sample_time
    M0 = human_mass_matrix(q0, seg)
    meta = {"source": "viscoarm.human.perturbation.simulate_perturbation", "seed": int(seed),
            "entry": ve.name, "truth": {"R": Rt.tolist(), "D": Dt.tolist()},
            "noise": asdict(noise), "design": {k: (list(v) if isinstance(v, tuple) else v)
                                               for k, v in asdict(design).items()},
            "segments": seg.to_dict()}
    return PerturbationLog(t=t, dq=meas[:, 0:2], dqd=meas[:, 2:4], dqdd=meas[:, 4:6],
                           dtau=dtau, inertia=M0, posture=q0, meta=meta)
