"""The one place that chooses how a simulated closed-loop run is executed: :func:`simulate`.

Engines (the same numbers to 1e-9, tested in ``tests/loop/test_fastloop.py``):

- ``"fused"``: the whole run in one compiled call (:func:`viscoarm.loop.fused.fast_run`), for
  the controllers it supports (:func:`viscoarm.loop.fused.unsupported` says why not);
- ``"reference"``: the plain runner (:func:`viscoarm.loop.reference.run_closed_loop`) driving a
  :class:`~viscoarm.equipment.simulated.SimulatedArm` through the I/O protocol, tick by tick;
  any controller;
- ``"auto"`` (default): fused when the controller is supported, else the reference.

One blow-up rule for both: a simulated state that becomes non-finite or larger than 1e6 (an
extreme but individually valid parameter set the integrator cannot follow) ends the run with a
:class:`SimulationBlowUp` naming the parameter set and the tick (``on_blowup="raise"``, the
default), or a ``"state blow-up"`` fault record first in ``run.faults`` (``on_blowup="record"``;
the ticks after it carry no meaning).
"""
from __future__ import annotations

import contextlib
import contextvars

import numpy as np

from ..equipment.ros2 import BLOWUP
from ..errors import ParameterError
from .recorder import runner_dt
from .run import Run

ENGINES = ("auto", "fused", "reference")
BLOWUP_POLICIES = ("raise", "record")
#: Why simulated runs are forbidden in this context (None: they are allowed); set by
#: :func:`no_simulation` around a study measured on a device.
_FORBIDDEN = contextvars.ContextVar("viscoarm_simulation_forbidden", default=None)


@contextlib.contextmanager
def no_simulation(reason: str):
    """Within the block, :func:`simulate` raises instead of running: a study measured on a
    device (``reproduce --device``) must take every run from its runner, and a code path that
    would fall back to the simulated arm fails loudly instead of mixing simulated rows in."""
    token = _FORBIDDEN.set(reason)
    try:
        yield
    finally:
        _FORBIDDEN.reset(token)


class SimulationBlowUp(ParameterError):
    """The simulated state blew up (non-finite or ``|x| > 1e6``): the parameter set cannot be
    integrated. A :class:`ParameterError` (exit code 2): the input is to blame, not the code."""

    def __init__(self, params_name: str, tick: int | None, dt: float):
        where = "during the run" if tick is None else f"at tick {tick} (t = {tick * dt:.3f} s)"
        super().__init__(f"preset {params_name}: expected an arm the simulation can integrate, "
                         f"got a state that blew up (non-finite or |x| > {BLOWUP:g}) {where}; "
                         "nothing written")
        self.tick = tick


def choose_engine(controller, engine: str = "auto") -> str:
    """``"fused"`` or ``"reference"`` for ``controller`` (see the module docstring).

    Raises
    ------
    ParameterError
        Unknown engine, or ``"fused"`` for a controller the fused loop cannot run.
    """
    from .fused import unsupported
    if engine not in ENGINES:
        raise ParameterError(f"engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    if engine == "reference":
        return engine
    reason = unsupported(controller)
    if engine == "fused" and reason is not None:
        raise ParameterError(reason)
    return "fused" if reason is None else "reference"


def simulate(params, controller, trajectory, *, engine: str = "auto",
             integrator: str | None = None, seed: int | None = 0, n_modes: int | None = None,
             q0=None, label: str | None = None, meta: dict | None = None,
             describe: bool = True, on_blowup: str = "raise") -> Run:
    """One closed-loop run of ``controller`` on the simulated arm of ``params``.

    Parameters
    ----------
    params : Params
        The simulated arm (the plant). The controller carries its own model (``controller.params``),
        which may differ (model mismatch); the run's kinematics and record use the controller's.
    controller : ControlSystem or any controller
        ``reset(q0)`` and ``step(k, q_meas) -> (volts (2,) [V], parts)``; built e.g. by
        :func:`viscoarm.control.system.make_controller`.
    trajectory : Trajectory
        Reference on the controller grid (``t[k] = k dt`` [s], ``q, qd`` (n, 2) [rad, rad/s]).
    engine : {"auto", "fused", "reference"}
    integrator : {"rk4", "ros2", "exp4"}, optional
        The simulated arm's integrator (default ``params.equipment.integrator``); the run
        records it in ``meta["integrator"]``.
    seed : int or None
        Encoder-noise seed.
    n_modes : int, optional
        Assumed modes of link 2 of the simulated arm (default ``params.arm.n_modes``).
    q0 : array_like (2,), optional
        Start posture [rad] (default ``trajectory.q[0]``).
    label, meta : optional
        The run's label and extra metadata.
    describe : bool
        Record ``controller.describe()`` in ``meta["controller"]`` (the operator's bisects for
        its critical k, ~30 ms; studies switch it off).
    on_blowup : {"raise", "record"}
        See the module docstring.

    Returns
    -------
    Run
        With ``meta["engine"]`` naming the engine that ran it.

    Examples
    --------
    >>> import viscoarm as va
    >>> p = va.load_params("paper").replace(**{"arm.n_modes": 0})
    >>> traj = va.default_trajectory(p)
    >>> run = va.simulate(p, va.make_controller(p, traj, feedforward="mechanical"), traj)
    >>> run.meta["engine"], run.q.shape
    ('fastloop (exp4)', (601, 2))
    >>> bool(run.rmse().max() < 0.02)          # rad, paper eq. 60
    True
    """
    if on_blowup not in BLOWUP_POLICIES:
        raise ParameterError(f"on_blowup: expected one of {', '.join(BLOWUP_POLICIES)}, "
                             f"got {on_blowup!r}")
    forbidden = _FORBIDDEN.get()
    if forbidden is not None:
        raise RuntimeError(f"simulate: expected no simulated run here ({forbidden}), got one "
                           f"for {getattr(controller, 'label', 'a controller')} on "
                           f"{getattr(trajectory, 'name', 'a trajectory')}")
    which = choose_engine(controller, engine)
    if integrator is not None:                # the simulated arm and its record use it
        params = params.replace(**{"equipment.integrator": integrator})
    dt = runner_dt(trajectory)
    if which == "fused":
        from .fused import fast_run
        run = fast_run(params, controller, trajectory, seed=seed, n_modes=n_modes, q0=q0,
                       label=label, meta=meta, describe=describe)
    else:
        run = _reference(params, controller, trajectory, seed=seed, n_modes=n_modes, q0=q0,
                         label=label, meta=meta, describe=describe, dt=dt)
    blown = [f for f in run.faults if f.get("kind") == "state blow-up"]
    if blown and on_blowup == "raise":
        raise SimulationBlowUp(params.name, None if which == "reference" and not run.t.size
                               else blown[0]["tick"], dt)
    return run


def _reference(params, controller, traj, *, seed, n_modes, q0, label, meta, describe, dt):
    """The reference engine under the blow-up rule (judged from the true state)."""
    from ..equipment.simulated import SimulatedArm
    from .reference import run_closed_loop
    dev = SimulatedArm(params, seed=0 if seed is None else seed, n_modes=n_modes)
    m = {"engine": "reference", **(meta or {})}
    kin = getattr(controller, "params", None) or params
    fault = {"kind": "state blow-up", "reason": f"non-finite or |x| > {BLOWUP:g} state; run stopped"}
    try:
        with np.errstate(all="ignore"):      # judged below from the state itself
            run = run_closed_loop(dev, controller, traj, params=kin, seed=seed, q0=q0,
                                  label=label, meta=m, describe=describe)
    except (ZeroDivisionError, FloatingPointError, OverflowError, np.linalg.LinAlgError):
        from .recorder import Recorder    # nothing left to keep: an empty run with the record
        return Recorder(traj).finish(meta=m, faults=[{"tick": 0, "t": 0.0, **fault}], cut=True)
    bad = ~(np.abs(run.q_true) < BLOWUP).all(axis=1)
    if bad.any():
        tick = int(np.argmax(bad))
        run.faults = [{"tick": tick, "t": tick * dt, **fault}] + list(run.faults)
    return run
