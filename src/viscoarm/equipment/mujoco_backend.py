"""MuJoCo backend: the rigid arm as an MJCF model generated from :class:`~viscoarm.params.Params`.

Optional extra ``viscoarm[mujoco]``; ``mujoco`` is imported only when a model is built, and a
missing install gives a :class:`~viscoarm.errors.ParameterError` naming the extra.

The model (:func:`mjcf_xml`) is the rigid arm of :mod:`viscoarm.dynamics.rigid` written as bodies
(horizontal plane, both hinges about z, gravity zero):

- ``link1`` (hinge ``shoulder``): the bar, mass m1 at L1/2, central inertia m1 L1^2 / 12;
  welded to it ``shoulder_rotor`` (massless, inertia I_s, on the shoulder axis) and
  ``elbow_stator`` (mass m_e, inertia I_e, at the elbow axis (L1, 0, 0));
- ``link2`` (hinge ``elbow`` at (L1, 0, 0)): mass m2 + m_tip at S2 / (m2 + m_tip), central inertia
  J2 - S2^2 / (m2 + m_tip); welded to it ``elbow_rotor`` (massless, inertia J_m + J_L on the
  elbow axis: the rotor and the set collar turn with link 2).

so that ``mj_fullM`` equals ``rigid.mass_matrix`` (a test checks it to 1e-9). Bodies that only
rotate about z need just their z inertia; the x and y moments are set equal to it, which satisfies
MuJoCo's triangle inequality and plays no role in planar motion.

:class:`MujocoArm` implements the :class:`~viscoarm.equipment.protocol.Equipment` protocol with the
same drive chain (:mod:`.chain`), the same joint friction and the same encoder model (noise drawn
from one ``numpy.random.Generator`` in the same order as :class:`~.simulated.SimulatedArm`), so any
controller runs on it unchanged. Viscous friction is MuJoCo's ``dof_damping = B`` (a passive force,
evaluated at every RK4 stage). The smooth Coulomb term ``F_c tanh(qd / v_c)`` is applied either

- ``coulomb="applied"`` (default): as ``qfrc_applied`` set before every ``mj_step`` from the
  velocity at the start of the step, i.e. held over the 4 RK4 stages (first order in h for that
  term; the usual way to add a custom force to MuJoCo), or
- ``coulomb="passive"``: inside MuJoCo's passive-force callback ``mjcb_passive``, evaluated at every
  RK4 stage like the rest of the ODE (the same ODE as SimulatedArm; slower: a Python call per
  stage; the callback is process-global and is installed only inside ``wait_until``).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..params import Params
from . import chain
from .protocol import STATUS_OK, Reading, check_q0

INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")
COULOMB_MODES = ("applied", "passive")


def _import_mujoco():
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ParameterError("backend 'mujoco': expected the optional extra installed "
                             f"(pip install 'viscoarm[mujoco]'), got ImportError: {exc}") from None
    return mujoco


def _inertial(pos, mass: float, izz: float) -> str:
    p = " ".join(repr(float(v)) for v in pos)
    i = repr(float(izz))
    return f'<inertial pos="{p}" mass="{float(mass)!r}" diaginertia="{i} {i} {i}"/>'


def mjcf_xml(params: Params, *, integrator: str = "RK4", timestep: float = 1e-3) -> str:
    """MJCF text of the rigid arm of ``params`` (see module docstring).

    Parameters
    ----------
    params : Params
        Arm parameters (``params.arm``); joint viscous friction B1, B2 [N m s/rad] becomes
        ``damping``.
    integrator : {"RK4", "Euler", "implicit", "implicitfast"}
        MuJoCo integrator.
    timestep : float
        MuJoCo step [s].

    Returns
    -------
    str
        The MJCF document.
    """
    if integrator not in INTEGRATORS:
        raise ParameterError(f"integrator: expected one of {', '.join(INTEGRATORS)}, "
                             f"got {integrator!r}")
    if not (isinstance(timestep, (int, float)) and math.isfinite(timestep) and timestep > 0):
        raise ParameterError(f"timestep: expected a positive number [s], got {timestep!r}")
    a = params.arm
    m2t = a.m2_total
    c2 = a.S2 / m2t
    i2c = a.J2 - m2t * c2**2            # central inertia of link 2 (bar + tip mass)
    return f"""<mujoco model="viscoarm-rigid">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option gravity="0 0 0" integrator="{integrator}" timestep="{float(timestep)!r}"/>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="shoulder" type="hinge" axis="0 0 1" damping="{a.B1!r}"/>
      {_inertial((a.L1 / 2, 0, 0), a.m1, a.m1 * a.L1**2 / 12.0)}
      <body name="shoulder_rotor" pos="0 0 0">
        {_inertial((0, 0, 0), 0.0, a.I_s)}
      </body>
      <body name="elbow_stator" pos="{a.L1!r} 0 0">
        {_inertial((0, 0, 0), a.m_e, a.I_e)}
      </body>
      <body name="link2" pos="{a.L1!r} 0 0">
        <joint name="elbow" type="hinge" axis="0 0 1" damping="{a.B2!r}"/>
        {_inertial((c2, 0, 0), m2t, i2c)}
        <body name="elbow_rotor" pos="0 0 0">
          {_inertial((0, 0, 0), 0.0, a.J_m + a.J_L)}
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def build_model(params: Params, *, integrator: str = "RK4", timestep: float = 1e-3):
    """Compiled ``(mujoco.MjModel, mujoco.MjData)`` of :func:`mjcf_xml`."""
    mujoco = _import_mujoco()
    model = mujoco.MjModel.from_xml_string(mjcf_xml(params, integrator=integrator,
                                                    timestep=timestep))
    return model, mujoco.MjData(model)


def full_mass_matrix(model, data) -> np.ndarray:
    """Dense joint-space inertia matrix [kg m^2] of the current ``data`` (after ``mj_forward``),
    shape (nv, nv); works with the MuJoCo 3 and 4 signatures of ``mj_fullM``."""
    mujoco = _import_mujoco()
    M = np.zeros((model.nv, model.nv))
    try:
        mujoco.mj_fullM(model, data, M)          # MuJoCo >= 4
    except TypeError:
        mujoco.mj_fullM(model, M, data.qM)       # MuJoCo 3
    return M


class MujocoArm:
    """The rigid arm stepped by MuJoCo behind the ``Equipment`` protocol.

    Parameters
    ----------
    params : Params
        Arm and equipment parameters (link 2 is rigid here whatever ``arm.n_modes`` says).
    seed : int
        Seed of the encoder noise (used by ``reset`` unless it is given one).
    integrator : {"RK4", "Euler", "implicit", "implicitfast"}
        MuJoCo integrator.
    timestep : float
        Largest MuJoCo step [s]; each ``wait_until`` span is cut into equal steps no longer.
    coulomb : {"applied", "passive"}
        How the smooth Coulomb friction enters (module docstring).
    """

    def __init__(self, params: Params, *, seed: int = 0, integrator: str = "RK4",
                 timestep: float = 1e-3, coulomb: str = "applied"):
        if coulomb not in COULOMB_MODES:
            raise ParameterError(f"coulomb: expected one of {', '.join(COULOMB_MODES)}, "
                                 f"got {coulomb!r}")
        self._mj = _import_mujoco()
        self.params = params
        self.integrator = integrator
        self.timestep = float(timestep)
        self.coulomb = coulomb
        self.model, self.data = build_model(params, integrator=integrator, timestep=timestep)
        eq = params.equipment
        self.counts_per_rev = tuple(int(c) for c in eq.encoder_counts)
        self._fc = np.asarray(eq.coulomb, float)
        self._vc = float(eq.coulomb_velocity)
        self._noise = np.asarray(eq.encoder_noise, float)
        self._seed = seed
        self.reset(seed=seed)

    # -- protocol ----------------------------------------------------------------------------
    def reset(self, *, q0=None, seed: int | None = None) -> Reading:
        """Place the arm at rest at ``q0`` [rad] (default (0, 0)), t = 0; reseed the noise."""
        q0 = check_q0(q0)
        self._seed = self._seed if seed is None else seed
        self.rng = np.random.default_rng(self._seed)
        self._mj.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q0
        self.data.qvel[:] = 0.0
        self._mj.mj_forward(self.model, self.data)
        self.t = 0.0
        self.volts = np.zeros(2)
        self.v_da = np.zeros(2)
        self.tau_m = np.zeros(2)
        self.status = STATUS_OK
        return self.read()

    def write(self, volts) -> None:
        """Command voltages [V] (2,), held until the next write (same chain as SimulatedArm)."""
        v = np.asarray(volts, float).reshape(2)
        eq = self.params.equipment
        self.volts = v
        self.v_da, self.tau_m, limited = chain.motor_torque(v, eq)
        self.status = chain.write_status(v, limited, eq)

    def wait_until(self, t: float) -> None:
        """Step MuJoCo from the current time to ``t`` [s] under the held motor torque."""
        span = t - self.t
        if span <= 1e-12:
            return
        nsub = max(1, math.ceil(span / self.timestep - 1e-9))
        self.model.opt.timestep = span / nsub
        m, d, mj = self.model, self.data, self._mj
        fc, vc, tau = self._fc, self._vc, self.tau_m
        if self.coulomb == "applied":
            for _ in range(nsub):
                d.qfrc_applied[:] = tau - fc * np.tanh(d.qvel / vc)
                mj.mj_step(m, d)
        else:
            d.qfrc_applied[:] = tau

            def passive(_m, dd):
                dd.qfrc_passive[:] -= fc * np.tanh(dd.qvel / vc)

            mj.set_mjcb_passive(passive)
            try:
                for _ in range(nsub):
                    mj.mj_step(m, d)
            finally:
                mj.set_mjcb_passive(None)
        self.t = t

    def read(self) -> Reading:
        """Encoder counts (with edge noise) and time; ``info`` holds the true state and torque."""
        q = np.array(self.data.qpos[:2])
        noise = self.rng.standard_normal(2) * self._noise
        counts = chain.encoder_counts(q, self.params.equipment, noise)
        info = {"q_true": q, "qd_true": np.array(self.data.qvel[:2]), "tau": self.tau_m.copy(),
                "v_da": self.v_da.copy(), "modes": np.zeros(0)}
        return Reading(t=self.t, counts=counts, status=self.status, info=info)

    def close(self) -> None:
        """Zero the outputs (the model is freed with the object)."""
        self.write(np.zeros(2))

    # -- diagnostics ---------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """True state (q, qd) [rad, rad/s], copy, shape (4,)."""
        return np.concatenate([self.data.qpos[:2], self.data.qvel[:2]])

    def mass_matrix(self, q) -> np.ndarray:
        """M(q) [kg m^2] (2, 2) computed by MuJoCo (``mj_fullM``) at angles ``q`` [rad], in a
        scratch ``MjData`` (the simulation state is not touched)."""
        d = self._mj.MjData(self.model)
        d.qpos[:] = np.asarray(q, float)
        self._mj.mj_forward(self.model, d)
        return full_mass_matrix(self.model, d)
