"""Scaling human joint viscoelasticity to the robot (paper section 4.1, Figure 6).

The robot's inertias are 30-50 times smaller than a human arm's and its elbow torque constant is
small, so human-sized R and D would need tens of amperes. The method used here (REFERENCE.md
section 7, an assumption: the paper does not say how it scaled):

    S = diag(sqrt(M_robot,ii(q_robot) / M_human,ii(q_human))),
    R_robot = S R_human S,      D_robot = S D_human S,

with ``M_human`` the human arm's inertia (the entry's segment data through the same two-link
formula as the robot's, :mod:`viscoarm.human.segments`) at the entry's posture and ``M_robot``
from :func:`viscoarm.dynamics.mass_matrix` at the robot posture (default
:data:`DEFAULT_ROBOT_POSTURE`, the start posture of the default study).

What it keeps, exactly: each joint's natural frequency ``sqrt(R_ii / M_ii)`` and damping ratio
``D_ii / (2 sqrt(R_ii M_ii))``, symmetry and positive definiteness (a congruence with a positive
diagonal ``S``), and the coupling ratios ``R_12 / sqrt(R_11 R_22)``. What it keeps only
approximately: the coupled modes (eigenvalues of ``M^-1 R``), because the inertial coupling
``M_12 / sqrt(M_11 M_22)`` of the robot (0.23 at 90 deg) differs from the human's (0.49), and the
hand-space ellipse, because the link lengths differ. Both are reported
(:class:`ScaledViscoelasticity`), before and after.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..dynamics import mass_matrix
from ..errors import ParameterError
from ..params import Params, per_joint
from .handspace import ellipse, hand_stiffness
from .library import (DEFAULT_ENTRY, Viscoelasticity, load_viscoelasticity,
                      viscoelasticity_from_matrices)
from .segments import ArmSegments, human_mass_matrix

#: Robot posture for scaling [rad]: the default study's start posture (30 deg, 90 deg)
#: (REFERENCE.md section 7; assumed, the paper does not print its trajectory).
DEFAULT_ROBOT_POSTURE = (np.pi / 6.0, np.pi / 2.0)
#: Joint error used for the drive-effort check [rad] (a typical tracking error scale, assumed).
EFFORT_ERROR = 0.05

METHOD = ("per-joint inertia ratio: S = diag(sqrt(M_robot,ii(q_robot) / M_human,ii(q_human))), "
          "R_robot = S R_human S, D_robot = S D_human S; keeps each joint's natural frequency "
          "sqrt(R_ii/M_ii) and damping ratio D_ii/(2 sqrt(R_ii M_ii)), symmetry and positive "
          "definiteness")


@dataclass(frozen=True)
class LoopModes:
    """Natural frequencies and damping ratios of ``M qdd + D qd + R q = 0`` at one posture.

    Attributes
    ----------
    joint_frequency : ndarray, shape (2,)
        Per-joint ``sqrt(R_ii / M_ii)`` [rad/s].
    joint_damping : ndarray, shape (2,)
        Per-joint ``D_ii / (2 sqrt(R_ii M_ii))`` [-].
    modal_frequency : ndarray, shape (2,)
        Undamped coupled natural frequencies, square roots of the eigenvalues of ``M^-1 R``
        (ascending) [rad/s].
    modal_damping : ndarray, shape (2,)
        Modal damping ratios ``phi^T D phi / (2 omega phi^T M phi)`` on the undamped mode shapes
        ``phi`` (exact when D is proportional, the usual approximation otherwise) [-].
    poles : ndarray of complex, shape (4,)
        Exact eigenvalues of the state matrix ``[[0, I], [-M^-1 R, -M^-1 D]]`` [1/s].
    """

    joint_frequency: np.ndarray
    joint_damping: np.ndarray
    modal_frequency: np.ndarray
    modal_damping: np.ndarray
    poles: np.ndarray

    def to_dict(self) -> dict:
        """JSON-serialisable dict (frequencies in rad/s and Hz)."""
        return {"joint_frequency_rad_s": self.joint_frequency.tolist(),
                "joint_frequency_hz": (self.joint_frequency / (2 * np.pi)).tolist(),
                "joint_damping": self.joint_damping.tolist(),
                "modal_frequency_rad_s": self.modal_frequency.tolist(),
                "modal_frequency_hz": (self.modal_frequency / (2 * np.pi)).tolist(),
                "modal_damping": self.modal_damping.tolist(),
                "poles": [[p.real, p.imag] for p in self.poles]}


def loop_modes(M, R, D) -> LoopModes:
    """Natural frequencies and damping ratios of ``M qdd + D qd + R q = 0``.

    Parameters
    ----------
    M : array_like, shape (2, 2)
        Inertia [kg m^2], symmetric positive definite.
    R : array_like, shape (2, 2)
        Stiffness [N m/rad], symmetric positive definite.
    D : array_like, shape (2, 2)
        Viscosity [N m s/rad].

    Returns
    -------
    LoopModes
    """
    M, R, D = (np.asarray(a, dtype=float) for a in (M, R, D))
    m, r, d = np.diag(M), np.diag(R), np.diag(D)
    import scipy.linalg
    w2, phi = scipy.linalg.eigh(R, M)          # R phi = w^2 M phi, phi^T M phi = I
    w = np.sqrt(w2)
    zeta = np.einsum("ik,ij,jk->k", phi, D, phi) / (2.0 * w)
    A = np.block([[np.zeros((2, 2)), np.eye(2)],
                  [-np.linalg.solve(M, R), -np.linalg.solve(M, D)]])
    poles = np.linalg.eigvals(A)
    poles = poles[np.lexsort((poles.imag, np.abs(poles)))]
    return LoopModes(joint_frequency=np.sqrt(r / m), joint_damping=d / (2.0 * np.sqrt(r * m)),
                     modal_frequency=w, modal_damping=zeta, poles=poles)


@dataclass(frozen=True)
class ScaledViscoelasticity:
    """Human viscoelasticity scaled to the robot, with what was kept (module docstring).

    Attributes
    ----------
    R : ndarray, shape (2, 2)
        Robot joint stiffness [N m/rad].
    D : ndarray, shape (2, 2)
        Robot joint viscosity [N m s/rad].
    human : Viscoelasticity
        The entry that was scaled.
    S : ndarray, shape (2, 2)
        Diagonal scaling matrix [-] (``R = S R_human S``).
    method : str
    q_robot : ndarray, shape (2,)
        Robot posture of the scaling [rad].
    q_human : ndarray, shape (2,)
        Human posture of the scaling [rad].
    M_robot, M_human : ndarray, shape (2, 2)
        Inertias at those postures [kg m^2].
    before : LoopModes
        Human arm: ``M_human``, ``R_human``, ``D_human``.
    after : LoopModes
        Robot: ``M_robot``, ``R``, ``D`` (controller only).
    after_with_friction : LoopModes
        Robot with its joint viscous friction added, ``D + diag(B1, B2)``.
    hand_before, hand_after : tuple
        Hand stiffness ellipse ``(major [N/m], minor [N/m], angle [rad])`` of the human arm at
        ``q_human`` and of the robot at ``q_robot``.
    """

    R: np.ndarray
    D: np.ndarray
    human: Viscoelasticity
    S: np.ndarray
    method: str
    q_robot: np.ndarray
    q_human: np.ndarray
    M_robot: np.ndarray
    M_human: np.ndarray
    before: LoopModes
    after: LoopModes
    after_with_friction: LoopModes
    hand_before: tuple
    hand_after: tuple

    @property
    def frequencies_before(self) -> np.ndarray:
        """Coupled natural frequencies of the human arm [rad/s], shape (2,)."""
        return self.before.modal_frequency

    @property
    def frequencies_after(self) -> np.ndarray:
        """Coupled natural frequencies of the robot loop [rad/s], shape (2,)."""
        return self.after.modal_frequency

    @property
    def damping_before(self) -> np.ndarray:
        """Modal damping ratios of the human arm [-], shape (2,)."""
        return self.before.modal_damping

    @property
    def damping_after(self) -> np.ndarray:
        """Modal damping ratios of the robot loop [-], shape (2,)."""
        return self.after.modal_damping

    def viscoelasticity(self) -> Viscoelasticity:
        """The scaled matrices as a (validated) :class:`Viscoelasticity` at ``q_robot``."""
        return viscoelasticity_from_matrices(
            self.R, self.D, name=f"{self.human.name}-scaled", posture=self.q_robot,
            citation=self.human.citation, kind="user",
            source=f"scaled from {self.human.name}: {self.method}")

    def to_dict(self) -> dict:
        """JSON-serialisable dict of everything above."""
        def ell(e):
            return {"major_N_per_m": float(e[0]), "minor_N_per_m": float(e[1]),
                    "angle_rad": float(e[2]), "angle_deg": float(np.degrees(e[2]))}
        return {"method": self.method, "human": self.human.to_dict(),
                "R": self.R.tolist(), "D": self.D.tolist(), "S": np.diag(self.S).tolist(),
                "q_robot_rad": self.q_robot.tolist(),
                "q_robot_deg": np.degrees(self.q_robot).tolist(),
                "q_human_rad": self.q_human.tolist(),
                "M_robot": self.M_robot.tolist(), "M_human": self.M_human.tolist(),
                "before": self.before.to_dict(), "after": self.after.to_dict(),
                "after_with_friction": self.after_with_friction.to_dict(),
                "hand_before": ell(self.hand_before), "hand_after": ell(self.hand_after)}


def scale_to_robot(ve: Viscoelasticity, params: Params, q_robot=None, *, q_human=None,
                   segments: ArmSegments | dict | None = None) -> ScaledViscoelasticity:
    """Scale human joint viscoelasticity to the robot, keeping per-joint frequencies and
    damping ratios (module docstring; paper section 4.1, eq. 51-52).

    Parameters
    ----------
    ve : Viscoelasticity
        Human entry with posture and segment data.
    params : Params
        Robot parameters (``viscoarm.params.load_params("paper")``).
    q_robot : array_like, shape (2,), optional
        Robot posture [rad]; default :data:`DEFAULT_ROBOT_POSTURE` (30 deg, 90 deg).
    q_human : array_like, shape (2,), optional
        Human posture [rad]; default ``ve.posture``.
    segments : ArmSegments or dict, optional
        Human segment data; default ``ve.segments``.

    Returns
    -------
    ScaledViscoelasticity

    Raises
    ------
    ParameterError
        If the entry has no posture or no segment data and none is given, or a posture is not
        2 finite numbers.
    """
    if not isinstance(params, Params):
        raise ParameterError(f"params: expected viscoarm.params.Params, got {type(params).__name__}")
    qh = ve.posture if q_human is None else q_human
    if qh is None:
        raise ParameterError(f"{ve.name}: posture: expected the human posture [rad] to scale "
                             "(in the entry or as q_human=), got none")
    seg = segments if segments is not None else ve.arm
    if seg is None:
        raise ParameterError(f"{ve.name}: segments: expected human arm segment data to scale "
                             "(in the entry or as segments=), got none")
    if not isinstance(seg, ArmSegments):
        seg = ArmSegments.from_mapping(dict(seg), f"{ve.name}: segments")
    qr = np.asarray(DEFAULT_ROBOT_POSTURE if q_robot is None else q_robot, dtype=float)
    qh = np.asarray(qh, dtype=float)
    for what, q in (("q_robot", qr), ("q_human", qh)):
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            raise ParameterError(f"{what}: expected 2 finite angles [rad], got {q.tolist()!r}")
    Mr = mass_matrix(qr, params)
    Mh = human_mass_matrix(qh, seg)
    S = np.diag(np.sqrt(np.diag(Mr) / np.diag(Mh)))
    R = S @ ve.R @ S
    D = S @ ve.D @ S
    R, D = 0.5 * (R + R.T), 0.5 * (D + D.T)
    B = np.diag([params.arm.B1, params.arm.B2])
    hb = ellipse(hand_stiffness(qh, ve.R, seg))
    ha = ellipse(hand_stiffness(qr, R, params))
    return ScaledViscoelasticity(
        R=R, D=D, human=ve, S=S, method=METHOD, q_robot=qr, q_human=qh, M_robot=Mr, M_human=Mh,
        before=loop_modes(Mh, ve.R, ve.D), after=loop_modes(Mr, R, D),
        after_with_friction=loop_modes(Mr, R, D + B),
        hand_before=tuple(float(v) for v in hb), hand_after=tuple(float(v) for v in ha))


@lru_cache(maxsize=8)
def _default_entry() -> Viscoelasticity:
    return load_viscoelasticity(DEFAULT_ENTRY)


def default_gains(params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Feedback gains of the default study: Shadmehr & Mussa-Ivaldi 1994 scaled to the robot
    at (30 deg, 90 deg) (paper eq. 51, ``C(e) = D e_dot + R e``).

    Parameters
    ----------
    params : Params
        Robot parameters.

    Returns
    -------
    R : ndarray, shape (2, 2)
        Stiffness [N m/rad] (about [[0.49, 0.093], [0.093, 0.117]] for the paper preset).
    D : ndarray, shape (2, 2)
        Viscosity [N m s/rad] (about [[0.076, 0.014], [0.014, 0.017]]).
    """
    sc = scale_to_robot(_default_entry(), params)
    return sc.R.copy(), sc.D.copy()


@dataclass(frozen=True)
class FeedbackEffort:
    """Worst-case drive effort of the feedback ``tau = R e + D ed`` for ``|e_j| <= e``,
    ``|ed_j| <= ed`` (the sign combination that maximises each joint's torque).

    Attributes
    ----------
    error : float
        Joint angle error bound [rad].
    error_rate : float
        Joint velocity error bound [rad/s].
    torque : ndarray, shape (2,)
        ``sum_j |R_ij| e + |D_ij| ed`` [N m].
    current : ndarray, shape (2,)
        ``torque / Kt`` [A].
    voltage : ndarray, shape (2,)
        ``current / (servo_gain * buffer_gain)`` [V], the DA command.
    current_limit : ndarray, shape (2,)
        Servo amplifier current limit [A].
    da_range : float
        DA output range [V].
    """

    error: float
    error_rate: float
    torque: np.ndarray
    current: np.ndarray
    voltage: np.ndarray
    current_limit: np.ndarray
    da_range: float

    @property
    def within_limits(self) -> bool:
        """True if both joints stay under the current limit and inside the DA range."""
        return bool(np.all(self.current <= self.current_limit)
                    and np.all(self.voltage <= self.da_range))

    def to_dict(self) -> dict:
        """JSON-serialisable dict."""
        return {"error_rad": self.error, "error_rate_rad_s": self.error_rate,
                "torque_Nm": self.torque.tolist(), "current_A": self.current.tolist(),
                "voltage_V": self.voltage.tolist(),
                "current_limit_A": self.current_limit.tolist(), "da_range_V": self.da_range,
                "within_limits": self.within_limits}


def feedback_effort(R, params: Params, error: float = EFFORT_ERROR, D=None,
                    error_rate: float = 0.0) -> FeedbackEffort:
    """Peak torque, current and DA voltage the feedback needs for a given error bound.

    Parameters
    ----------
    R : array_like, shape (2, 2)
        Stiffness [N m/rad].
    params : Params
        Robot parameters (``equipment.Kt``, ``servo_gain``, ``buffer_gain``, ``current_limit``).
    error : float
        Bound on each joint's angle error [rad] (default 0.05).
    D : array_like, shape (2, 2), optional
        Viscosity [N m s/rad]; only used with ``error_rate > 0``.
    error_rate : float
        Bound on each joint's velocity error [rad/s].

    Returns
    -------
    FeedbackEffort
    """
    eq = params.equipment
    R = np.abs(np.asarray(R, dtype=float))
    tau = R.sum(axis=1) * float(error)
    if D is not None and error_rate:
        tau = tau + np.abs(np.asarray(D, dtype=float)).sum(axis=1) * float(error_rate)
    current = tau / per_joint(eq.Kt)
    volts = current / (per_joint(eq.servo_gain) * per_joint(eq.buffer_gain))
    return FeedbackEffort(error=float(error), error_rate=float(error_rate), torque=tau,
                          current=current, voltage=volts,
                          current_limit=per_joint(eq.current_limit), da_range=float(eq.da_range))
