"""Fused compiled closed loop: a whole run of a :class:`~viscoarm.control.system.ControlSystem` on
the simulated arm in one numba call (kernels in :mod:`._fastkernel`).

The plain reference path is ``run_closed_loop(SimulatedArm(params, seed=s), controller, traj,
seed=s)``: Python objects exchanging one tick at a time through the I/O protocol. The fused path
runs the same arithmetic in the same order, with the encoder noise pre-drawn from the same
``numpy.random.Generator`` stream (``reset`` reads once, then one read per tick k > 0, then the
runner's final read: n + 1 draws of 2), so :func:`fast_run` returns the same :class:`Run` (tests:
equal to 1e-9 for PD, viscoelastic, mechanical feedforward and every operator structure, rigid and
flexible). :func:`fast_run_many` runs N plants (parameter sets) against one controller in one call
and returns only the per-run metrics: the inner loop of the Monte Carlo study.

What the fused path supports: feedback with 2x2 matrices ``R, D``
(:class:`~viscoarm.control.feedback.ViscoelasticFeedback`, :class:`~viscoarm.control.feedback.PDFeedback`),
any feedforward (only its ``plan(traj)`` is used: a feedforward sees only the reference), the
:class:`~viscoarm.control.velocity.VelocityEstimator` and the
:class:`~viscoarm.control.operators.OperatorCompensator` (all structures). Anything else raises
:class:`~viscoarm.errors.ParameterError`; use the reference path for it.

Integrators (``integrator=``, default ``params.equipment.integrator``, the simulated arm's own):

- ``"rk4"`` (the reference): classical RK4 with SimulatedArm's substep rule
  (``h <= max_step``, ``omega_max h <= mode_step_factor``). With one mode at EI = 359 N m^2 the
  free-joint mode is at 3.3 kHz, so that is about 430 substeps per 10 ms tick. The rigid and the
  one-mode arms use scalar kernels (:mod:`._fastkernel`) that give the numbers of
  ``kernels.rk4_advance`` bit for bit at a third to a quarter of its cost; more modes use the
  array kernel.
- ``"ros2"``: the second-order L-stable Rosenbrock-W method ROS2 (Verwer, Spee, Blom &
  Hundsdorfer 1999, SIAM J Sci Comput 20:1456) with a step of ``implicit_step`` (default
  ``params.equipment.max_step`` = 1 ms), its Jacobian by finite differences once per tick
  (viscous friction in it, the stiff smooth-Coulomb term left explicit: a Jacobian frozen over
  the tick would damp a stick-slip transition wrongly). The one-mode arm has a scalar kernel
  that uses the structure of the Jacobian (3x3 solve instead of 6x6; equal to the generic
  kernel to ~2e-12 at a 1 ms step and ~2e-9 for one 10 ms step, tested with bounds 1e-10 and
  1e-8: the generic kernel's finite-difference kinematic rows are the difference). It does not
  resolve the modal transient that each torque step excites (free-joint mode 3.3 kHz, damping
  ratio 0.19, decay time 0.25 ms): it damps it within a step and keeps the quasi-static
  deflection.

  Its accuracy (``viscoarm bench`` benchmark 1: full controller on the 6 s default reach,
  integration error of each run on its own held torques against RK4 at a quarter of the
  reference substep, links 1 / 2; an encoder count is 3.8e-4 / 1.5e-3 rad): ROS2 6.4e-5 /
  3.0e-4 rad at 1 ms, 1.2e-5 / 7.4e-5 at 0.5 ms, 7.7e-7 / 4.3e-5 at 0.25 ms: its own
  second-order step error, 4-5x smaller from 1 to 0.5 ms (the same with the Coulomb friction
  removed); below about 0.25 ms (h omega ~ 5) the step starts to resolve the mode and the error
  no longer falls steadily (order reduction; an open-loop case in the SimulatedArm tests). The
  RK4 reference: 1.6e-8 / 4.1e-7. For comparison, the rigid
  arm's RK4 path at its 1 ms step is 1.5e-5 / 1.5e-4 against DOP853; that error is the smooth
  Coulomb friction at velocity reversals (``coulomb_velocity`` = 1e-3 rad/s; without it,
  1e-10). In the closed loop, where one flipped encoder count makes runs diverge at the count
  level, integrators are compared on RMSE distributions: over 40 noise seeds the mean paired
  RMSE difference to RK4 is -0.09 +- 0.05 / -0.05 +- 0.05 mrad with ROS2 at 1 ms (1.3 % /
  0.9 %; +- one standard error) and within 1.5 standard errors of zero at 0.5, 0.25, 0.1 and
  0.05 ms, against a seed-to-seed spread of 0.3 mrad (``viscoarm bench`` repeats this on the
  same 40 seeds, 1 and 0.5 ms, with the standard errors; the paired differences are heavy-tailed,
  since a run either flips a count early or not, so subsets of 8 or 16 seeds can stray by 3
  standard errors). Cost on a 2-core EPYC per 6 s run: 1.3 ms (1 ms step) and 2.5 ms (0.5 ms)
  against 80 ms for the scalar RK4 kernel. The fast path for flexible sweeps; RK4
  stays the reference.
- ``"exp4"``: the adaptive exponential Runge-Kutta integrator of
  :mod:`viscoarm.equipment.expint`, which solves the linearised modal subsystem exactly and
  resolves what its remainder does (torque steps, Coulomb friction across velocity reversals)
  under the error per step ``exp_tolerance``; one call per tick, the scalar one-mode kernel or
  the generic one; on the rigid arm it is RK4 (the same numbers). On the full-controller 6 s
  reach (``viscoarm bench``, benchmark 1): max joint-angle error 3.7e-8 / 3.6e-8 rad against the
  tight reference (RK4: 9.8e-9 / 1.6e-7) at 0.12-0.13x the fused RK4 loop's time, and the
  same RMSE as RK4 over 40 noise seeds (mean paired difference -0.002 +- 0.003 / -0.005 +- 0.005
  mrad). The default (``equipment.integrator``): it meets the accuracy aim, not the 0.1x
  time aim (see the parameter's docstring).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..control.feedback import ViscoelasticFeedback, chain_gain
from ..control.operators import OperatorCompensator
from ..control.velocity import VelocityEstimator
from ..equipment.protocol import check_q0
from ..equipment.simulated import SimulatedArm, check_integrator
from ..errors import ParameterError
from ..params import INTEGRATORS, Params  # noqa: F401 (INTEGRATORS: re-exported)
from . import _kernel as K
from .recorder import Recorder, run_meta, runner_dt
from .run import Run

assert set(K.INTEGRATOR_CODES) == set(INTEGRATORS)      # one kernel code per integrator


#: length of a plant's packed drive-chain and integrator settings (layout in :mod:`._kernel`)
EQP_SIZE = 28


# ------------------------------------------------------------------------------------ packing
@dataclass(frozen=True)
class PlantPack:
    """The simulated arm of one parameter set as the kernel's arrays.

    Attributes
    ----------
    consts : ndarray
        ``FlexibleModel.pack()`` (mode data, inertias).
    fric, fric_j : ndarray (5,)
        (B1, B2, Fc1, Fc2, v_c) [N m s/rad, N m, rad/s]; ``fric_j`` without Coulomb (ROS2 Jacobian).
    eqp : ndarray (28,)
        Drive chain, encoder and integrator settings (layout in :mod:`._fastkernel`).
    noise_std : ndarray (2,)
        Encoder noise [counts].
    dof : int
        2 + number of modes.
    h_target : float
        RK4's substep bound [s] (SimulatedArm's rule with RK4, whatever ``integrator`` is; not
        ``SimulatedArm.h_target``, which is the step in use).
    integrator : str
        ``"rk4"``, ``"ros2"`` or ``"exp4"`` (resolved: never None).
    implicit_step : float
        ROS2 step [s].
    counts_per_rev : tuple of int
    """

    consts: np.ndarray
    fric: np.ndarray
    fric_j: np.ndarray
    eqp: np.ndarray
    noise_std: np.ndarray
    dof: int
    h_target: float
    integrator: str
    implicit_step: float
    counts_per_rev: tuple

    def nsub(self, n: int, dt: float) -> np.ndarray:
        """Substeps of every tick (n,) for the runner's grid ``(k + 1) dt`` (SimulatedArm's rule
        for RK4, and for EXP4, which is RK4 on the rigid arm and ignores them otherwise;
        ``ceil(span / implicit_step)`` for ROS2)."""
        k = np.arange(n)
        span = (k + 1) * dt - k * dt
        h = self.implicit_step if self.integrator == "ros2" else self.h_target
        return np.maximum(1, np.ceil(span / h - 1e-9)).astype(np.int64)

    def noise(self, seed, n: int) -> np.ndarray:
        """The n + 1 encoder noise draws [counts] (n + 1, 2) of a run with ``seed``."""
        rng = np.random.default_rng(seed)
        return rng.standard_normal((n + 1, 2)) * self.noise_std


@lru_cache(maxsize=32)
def _arm_constants(params: Params, n_modes: int | None):
    """(consts, fric, h_target, dof, omega_max) of ``SimulatedArm(params, n_modes=n_modes)``,
    cached: the modal data and the free-joint frequency cost ~7 ms per flexible parameter set."""
    arm = SimulatedArm(params, n_modes=n_modes, integrator="rk4")     # RK4's substep rule
    return (np.asarray(arm._consts, float).copy(), np.asarray(arm._fric, float).copy(),
            float(arm.h_target), int(arm.dof), float(arm.omega_max))


def pack_plant(params: Params, *, n_modes: int | None = None, integrator: str | None = None,
               implicit_step: float | None = None, dt: float | None = None) -> PlantPack:
    """Pack the simulated arm of ``params`` (model constants via :class:`SimulatedArm`, so the
    substep rule and mode data are the reference's own).

    Parameters
    ----------
    params : Params
    n_modes : int, optional
        Overrides ``params.arm.n_modes`` (0 = rigid).
    integrator : {"rk4", "ros2", "exp4"}, optional
        Default ``params.equipment.integrator``.
    implicit_step : float, optional
        ROS2 step [s] (default ``params.equipment.max_step``).
    dt : float, optional
        Runner tick [s] (default ``params.sample_time``).
    """
    integrator = check_integrator(integrator, params)
    eq = params.equipment
    h_imp = eq.max_step if implicit_step is None else implicit_step
    if not (isinstance(h_imp, (int, float)) and math.isfinite(h_imp) and h_imp > 0):
        raise ParameterError(f"implicit_step: expected a positive step [s], got {implicit_step!r}")
    consts, fric, h_target, dof, omega = _arm_constants(params, n_modes)
    consts, fric = consts.copy(), fric.copy()      # the cached arrays stay untouched
    fric_j = fric.copy()
    fric_j[2:4] = 0.0
    eqp = np.zeros(EQP_SIZE)
    eqp[0] = 2.0 * eq.da_range / 2**eq.da_bits
    eqp[1] = float(2 ** (eq.da_bits - 1))
    eqp[2] = eq.da_range
    for off, val in ((3, eq.buffer_gain), (5, eq.deadzone_right), (7, eq.deadzone_left),
                     (9, eq.deadzone_slope_right), (11, eq.deadzone_slope_left),
                     (13, eq.servo_gain), (15, eq.current_limit), (17, eq.Kt),
                     (19, eq.encoder_counts)):
        eqp[off:off + 2] = np.asarray(val, float)
    eqp[21] = h_target
    eqp[22] = params.sample_time if dt is None else dt
    eqp[23] = h_imp
    eqp[24] = K.INTEGRATOR_CODES[integrator]
    eqp[25] = eq.exp_tolerance
    eqp[26] = eq.exp_max_step
    eqp[27] = min(1.0 / omega, eq.exp_max_step) if omega > 0 else eq.exp_max_step
    return PlantPack(consts=consts, fric=fric, fric_j=fric_j, eqp=eqp,
                     noise_std=np.asarray(eq.encoder_noise, float), dof=dof,
                     h_target=h_target, integrator=integrator, implicit_step=float(h_imp),
                     counts_per_rev=tuple(int(c) for c in eq.encoder_counts))


@dataclass(frozen=True)
class ControllerPack:
    """A :class:`~viscoarm.control.system.ControlSystem` as the kernel's arrays (see module
    docstring for what is supported)."""

    ctl: np.ndarray
    plan: np.ndarray
    Sb: np.ndarray
    Sa: np.ndarray
    SPb: np.ndarray
    SPa: np.ndarray
    u_limit: np.ndarray
    params: Params
    label: str
    description: dict | None


def unsupported(controller) -> str | None:
    """Why the fused loop cannot run ``controller`` (a one-line reason), or None if it can:
    a :class:`~viscoarm.control.system.ControlSystem` with a 2x2 feedback, the plain velocity
    estimator and no operator or the :class:`OperatorCompensator` (module docstring)."""
    for attr in ("params", "feedback", "feedforward", "velocity", "volt_limit"):
        if not hasattr(controller, attr):
            return ("controller: expected a viscoarm.control.system.ControlSystem, "
                    f"got {type(controller).__name__} (no attribute {attr!r})")
    fb, vel, op = controller.feedback, controller.velocity, getattr(controller, "operator", None)
    if not isinstance(fb, ViscoelasticFeedback):
        return ("controller.feedback: expected ViscoelasticFeedback or PDFeedback for the fused "
                f"loop, got {type(fb).__name__}")
    if type(vel) is not VelocityEstimator:
        return ("controller.velocity: expected VelocityEstimator for the fused loop, "
                f"got {type(vel).__name__}")
    if op is not None and type(op) is not OperatorCompensator:
        return ("controller.operator: expected None or OperatorCompensator for the fused loop, "
                f"got {type(op).__name__}")
    return None


def pack_controller(controller, traj, *, describe: bool = True) -> ControllerPack:
    """Pack ``controller`` (a ControlSystem) for ``traj``: gains, estimator, operator filters and
    the feedforward plan ``controller.feedforward.plan(traj)`` [V] (n, 2).

    ``describe=False`` skips ``controller.describe()`` (the operator's description runs a
    bisection for its critical k; not needed for batches)."""
    if isinstance(controller, ControllerPack):
        if controller.plan.shape != (len(traj.t), 2):
            raise ParameterError(f"controller: expected a pack for {len(traj.t)} ticks, got one "
                                 f"for {controller.plan.shape[0]}")
        return controller
    reason = unsupported(controller)
    if reason is not None:
        raise ParameterError(reason)
    fb, vel, op = controller.feedback, controller.velocity, getattr(controller, "operator", None)
    params = controller.params
    n = len(traj.t)
    plan = np.ascontiguousarray(controller.feedforward.plan(traj), dtype=float)
    if plan.shape != (n, 2):
        raise ParameterError(f"feedforward.plan(traj): expected an array of shape ({n}, 2) [V], "
                             f"got {plan.shape}")
    ctl = np.zeros(17)
    ctl[0:4] = np.asarray(fb.R, float).ravel()
    ctl[4:8] = np.asarray(fb.D, float).ravel()
    ctl[8:10] = chain_gain(params)
    ctl[10] = vel.a
    ctl[11] = vel.dt
    ctl[12:14] = np.asarray(controller.volt_limit, float)
    one = np.ones((2, 1))
    Sb = Sa = SPb = SPa = one
    u_limit = np.full(2, np.inf)
    if op is not None:
        ctl[14] = K.OPERATOR_CODES[op.structure]
        ctl[15] = op.k
        Sb, Sa = op.ops.S.b, op.ops.S.a
        SPb, SPa = op.ops.SP.b, op.ops.SP.a
        if op.u_limit is not None:
            u_limit = np.broadcast_to(np.asarray(op.u_limit, float), (2,)).copy()
    desc = getattr(controller, "describe", None) if describe else None
    return ControllerPack(ctl=ctl, plan=plan, Sb=np.ascontiguousarray(Sb, float),
                          Sa=np.ascontiguousarray(Sa, float), SPb=np.ascontiguousarray(SPb, float),
                          SPa=np.ascontiguousarray(SPa, float), u_limit=u_limit, params=params,
                          label=getattr(controller, "label", "run"),
                          description=desc() if callable(desc) else None)


def _initial_state(traj, q0, dof) -> tuple[np.ndarray, np.ndarray]:
    q0 = check_q0(traj.q[0] if q0 is None else q0)
    x0 = np.zeros(2 * dof)
    x0[:2] = q0
    return q0, x0


# ------------------------------------------------------------------------------------ one run
def fast_run(params: Params, controller, traj, *, seed: int | None = 0, n_modes: int | None = None,
             q0=None, integrator: str | None = None, implicit_step: float | None = None,
             label: str | None = None, meta: dict | None = None, describe: bool = True) -> Run:
    """One closed-loop run in the fused compiled loop; the same :class:`Run` as
    ``run_closed_loop(SimulatedArm(params, n_modes=n_modes), controller, traj, seed=seed)``.

    Parameters
    ----------
    params : Params
        The simulated arm (plant) parameters; the controller carries its own (its model).
    controller : ControlSystem
        Built e.g. by :func:`viscoarm.control.system.make_controller`; it is not stepped (its
        state is untouched), only read.
    traj : Trajectory
        Reference on the controller grid.
    seed : int or None
        Encoder noise seed (None: 0, SimulatedArm's default).
    n_modes : int, optional
        Overrides ``params.arm.n_modes``.
    q0 : array_like (2,), optional
        Initial posture [rad] (default ``traj.q[0]``).
    integrator : {"rk4", "ros2", "exp4"}, optional
        See the module docstring (RK4 is the reference); default ``params.equipment.integrator``.
    implicit_step : float, optional
        ROS2 step [s].
    label, meta : optional
        As for ``run_closed_loop``.
    describe : bool
        Put ``controller.describe()`` in ``meta["controller"]`` like the runner does (False
        skips it: the operator's description bisects for its critical k, ~30 ms).
    """
    n = len(traj.t)
    dt = runner_dt(traj)
    plant = pack_plant(params, n_modes=n_modes, integrator=integrator,
                       implicit_step=implicit_step, dt=dt)
    cp = pack_controller(controller, traj, describe=describe)
    q0, x0 = _initial_state(traj, q0, plant.dof)
    noise = plant.noise(0 if seed is None else seed, n)
    nsub = plant.nsub(n, dt)
    ref_q = np.ascontiguousarray(traj.q, dtype=float)
    ref_qd = np.ascontiguousarray(traj.qd, dtype=float)
    rec = Recorder(traj)
    modes = rec.modal(plant.dof - 2)
    v_fb = rec.part("feedback")                  # the parts in the reference runner's order
    rec.part("feedforward")
    v_op = rec.part("operator")
    t0 = time.perf_counter()
    try:
        done, flag = K.closed_loop(x0, plant.consts, plant.fric, plant.fric_j, plant.eqp, nsub,
                                   cp.ctl, ref_q, ref_qd, cp.plan, noise, cp.Sb, cp.Sa, cp.SPb,
                                   cp.SPa, cp.u_limit, rec.q, rec.q_true, rec.qd_est,
                                   rec.volts, v_fb, v_op, rec.tau, rec.status, modes)
    except (ZeroDivisionError, ValueError):      # a blown-up state reached a singular solve
        done, flag = int(np.sum(np.isfinite(rec.volts[:, 0]))), 1
    wall = time.perf_counter() - t0
    rec.done = int(done)
    rec.parts["feedforward"][:done] = cp.plan[:done]      # a feedforward sees only the reference
    kin = cp.params if cp.params is not None else params
    faults = []
    if flag:
        tick = int(max(done - 1, 0))
        faults.append({"tick": tick, "t": tick * dt, "kind": "state blow-up",     # the keys of
                       "reason": f"non-finite or |x| > {K.BLOWUP:g} state; run stopped"})  # a
        # supervisor's FaultRecord (viscoarm.equipment.supervisor), so readers treat both alike
    m = run_meta(traj, params=kin, seed=seed, dt=dt, counts_per_rev=plant.counts_per_rev,
                 label=label or cp.label, device="SimulatedArm")
    m.update(wall_time_s=wall, engine=f"fastloop ({plant.integrator})",
             integrator=plant.integrator)
    if cp.description is not None:
        m["controller"] = cp.description
    if meta:
        m.update(meta)
    return rec.finish(params=kin, meta=m, faults=faults)


# ------------------------------------------------------------------------------------ many runs
#: outcome codes of :func:`fast_run_many`
OUTCOMES = {0: "ok", 1: "nan", 2: "diverged", 3: "fault"}


@dataclass
class ManyResult:
    """Metrics of N runs of :func:`fast_run_many`.

    Attributes
    ----------
    rmse : ndarray (N, 2)
        RMSE per link [rad] (paper eq. 60); NaN for stopped runs.
    outcome : ndarray of int64 (N,)
        0 ok, 1 nan (state blew up), 2 diverged (max |e| above the limit), 3 fault (joint or
        speed limit exceeded); see :data:`OUTCOMES`.
    max_error : ndarray (N, 2)
        max |q_ref - q| [rad].
    saturated : ndarray (N,)
        Fraction of ticks with a current-limit or DA-saturation status [-].
    """

    rmse: np.ndarray
    outcome: np.ndarray
    max_error: np.ndarray
    saturated: np.ndarray


def fast_run_many(param_sets, controller, traj, seeds, *, n_modes: int | None = None,
                  q0=None, integrator: str | None = None, implicit_step: float | None = None,
                  divergence: float = 0.5) -> ManyResult:
    """Run one controller against N plants (parameter sets) in one compiled call.

    Parameters
    ----------
    param_sets : sequence of Params
        The N simulated arms; all must have the same number of modes.
    controller : ControlSystem or ControllerPack
        Designed on the nominal parameters (its ``params``); the same for every run.
    traj : Trajectory
    seeds : sequence of int (N,)
        Encoder-noise seed of each run.
    n_modes : int, optional
        Overrides every set's ``arm.n_modes``.
    divergence : float
        A run whose max |e| exceeds this [rad] is flagged "diverged" (assumed 0.5 rad: ten times
        the reach's joint excursion scale, far beyond any tracking error).

    Returns
    -------
    ManyResult
        Equal to the per-run :func:`fast_run` (and so to the reference path) run by run.
    """
    param_sets = list(param_sets)
    seeds = list(seeds)
    if len(param_sets) != len(seeds):
        raise ParameterError(f"seeds: expected one per parameter set ({len(param_sets)}), "
                             f"got {len(seeds)}")
    if not (isinstance(divergence, (int, float)) and divergence > 0):
        raise ParameterError(f"divergence: expected a positive angle [rad], got {divergence!r}")
    N = len(param_sets)
    n = len(traj.t)
    dt = runner_dt(traj)
    cp = pack_controller(controller, traj, describe=False)
    if N == 0:
        z = np.zeros((0, 2))
        return ManyResult(z, np.zeros(0, np.int64), z.copy(), np.zeros(0))
    plants = [pack_plant(p, n_modes=n_modes, integrator=integrator, implicit_step=implicit_step,
                         dt=dt) for p in param_sets]
    dofs = {pl.dof for pl in plants}
    if len(dofs) != 1:
        raise ParameterError(f"param_sets: expected the same number of modes in every set, got "
                             f"dof {sorted(dofs)}")
    _, x0 = _initial_state(traj, q0, plants[0].dof)
    C = np.stack([pl.consts for pl in plants])
    FR = np.stack([pl.fric for pl in plants])
    FRJ = np.stack([pl.fric_j for pl in plants])
    EQ = np.stack([pl.eqp for pl in plants])
    NS = np.stack([pl.nsub(n, dt) for pl in plants])
    NO = np.stack([pl.noise(0 if s is None else s, n) for pl, s in zip(plants, seeds)])
    kin = cp.params
    q_lo = np.asarray(kin.arm.q_min, float)
    q_hi = np.asarray(kin.arm.q_max, float)
    qd_lim = np.asarray(kin.arm.qd_max, float)
    out = ManyResult(rmse=np.zeros((N, 2)), outcome=np.zeros(N, np.int64),
                     max_error=np.zeros((N, 2)), saturated=np.zeros(N))
    ref_q = np.ascontiguousarray(traj.q, dtype=float)
    ref_qd = np.ascontiguousarray(traj.qd, dtype=float)

    def batch(sl):
        K.closed_loop_many(x0, C[sl], FR[sl], FRJ[sl], EQ[sl], NS[sl], cp.ctl, ref_q, ref_qd,
                           cp.plan, NO[sl], cp.Sb, cp.Sa, cp.SPb, cp.SPa, cp.u_limit, qd_lim,
                           q_lo, q_hi, float(divergence), out.rmse[sl], out.outcome[sl],
                           out.max_error[sl], out.saturated[sl])
    try:
        batch(slice(0, N))
    except (ZeroDivisionError, ValueError):      # some run blew up into a singular solve:
        for r in range(N):                       # redo run by run, flag that one
            try:
                batch(slice(r, r + 1))
            except (ZeroDivisionError, ValueError):
                out.rmse[r] = np.nan
                out.outcome[r] = 1
                out.max_error[r] = np.nan
                out.saturated[r] = np.nan
    return out
