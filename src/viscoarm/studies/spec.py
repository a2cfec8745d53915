"""One closed-loop experiment as data: :class:`RunSpec`, and :func:`execute` that runs it.

A spec is picklable, so sweeps send specs to joblib workers or a Dask cluster
(:func:`viscoarm.studies.parallel.run_tasks`), unless it names a device runner (device runs are
serial, in the process that owns the device). The plant can differ from the controller's model
(``plant_params``, or ``mismatch`` for an inertia mismatch), which is how model mismatch is
studied: the controller, its nominal model and the mechanical feedforward are always built from
``params``. ``runner`` says where the run executes (:func:`viscoarm.loop.runner.closed_loop`):
on the simulated arm (None) or on a device, whose plant cannot be changed: there an inertia
mismatch m is realised on the model side (the controller's inertias scaled by 1/m).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..params import Params
from ..control.system import DEFAULT_K
from ..errors import ParameterError
from ..loop.runner import closed_loop

INERTIAL_FIELDS = ("rho1", "rho2", "m_e", "I_e", "I_s", "J_m", "J_L", "tip_mass")


def scale_inertia(params: Params, factor: float) -> Params:
    """Params whose every mass and inertia is multiplied by ``factor`` (M(q) scales exactly)."""
    a = params.arm
    return params.replace(**{f"arm.{f}": getattr(a, f) * factor for f in INERTIAL_FIELDS})


@dataclass
class RunSpec:
    """A closed-loop run to execute.

    Attributes
    ----------
    params : Params
        The controller's parameters (its model of the arm).
    traj : Trajectory
    feedforward : str or object
        ``"none"``, ``"mechanical"`` or a feedforward object (e.g. the SVR controller).
    feedback : str
        ``"viscoelastic"`` or ``"pd"``.
    k : float or None
        Operator design parameter (None: no operator loop).
    seed : int
        Sensor-noise seed of the simulated equipment.
    plant_params : Params, optional
        The simulated arm's parameters (default ``params``).
    n_modes : int, optional
        Assumed modes of the simulated link 2 (default ``plant_params.arm.n_modes``).
    label : str
    tags : dict
        Free JSON-able labels carried into ``run.meta["tags"]``.
    R : array_like, shape (2, 2), optional
        Viscoelastic feedback stiffness [N m/rad] (paper eq. 51); ``None``: the default gains
        (:func:`viscoarm.human.default_gains`). The PD feedback uses its diagonal.
    D : array_like, shape (2, 2), optional
        Viscoelastic feedback viscosity [N m s/rad]; ``None``: the default gains.
    integrator : {"exp4", "rk4", "ros2"}, optional
        Integrator of the simulated arm (default: the plant's ``equipment.integrator``, exp4 in
        the shipped presets): EXP4, RK4 (the reference) or ROS2 at ``max_step``
        (:mod:`viscoarm.loop.fused`).
    mismatch : float
        True over modelled inertia [-] (1: none). On the simulated arm the plant's masses and
        inertias are scaled by it (:func:`scale_inertia`); on a device, whose arm is what it
        is, the controller's model is scaled by its inverse.
    runner : DeviceRunner or None
        Where the run executes (None: the simulated arm of ``plant_params``).
    """

    params: Params
    traj: object
    feedforward: object = "none"
    feedback: str = "viscoelastic"
    k: float | None = DEFAULT_K
    seed: int = 0
    plant_params: Params | None = None
    n_modes: int | None = None
    label: str = "run"
    tags: dict = field(default_factory=dict)
    R: object = None
    D: object = None
    integrator: str | None = None
    mismatch: float = 1.0
    runner: object = None

    def replace(self, **kw) -> "RunSpec":
        return dataclasses.replace(self, **kw)


def execute(spec: RunSpec, *, fast: bool = True):
    """Run ``spec`` and return the :class:`Run`.

    On the simulated arm (``spec.runner`` None) through :func:`viscoarm.loop.engine.simulate`:
    ``fast=True`` the fused compiled loop (the same numbers as the reference engine to 1e-9 with
    either integrator, tested), ``fast=False`` the reference engine (the runner driving a
    ``SimulatedArm`` through the I/O protocol). A blown-up state is recorded in ``run.faults``,
    not raised (a sweep goes on). On a device (``spec.runner``), through
    :func:`viscoarm.loop.runner.closed_loop`; ``plant_params`` must then be None (the device is
    the plant) and ``mismatch`` scales the model instead. ``run.meta["feedback"]`` records the
    feedback gains used ([N m/rad], [N m s/rad]) and ``run.meta["gains_source"]`` where they
    came from (default gains or ``"user"``).
    """
    from ..control.system import make_controller

    model = spec.params
    plant = spec.plant_params or spec.params
    if spec.runner is not None:
        if spec.plant_params is not None:
            raise ParameterError(f"run {spec.label!r} plant_params: expected none on a device "
                                 f"(the device is the plant), got {spec.plant_params.name!r}")
        if spec.mismatch != 1.0:
            model = scale_inertia(spec.params, 1.0 / spec.mismatch)
    elif spec.mismatch != 1.0:
        plant = scale_inertia(plant, spec.mismatch)
    ctrl = make_controller(model, spec.traj, feedforward=spec.feedforward,
                           feedback=spec.feedback, k=spec.k, R=spec.R, D=spec.D)
    if spec.integrator is not None:          # the run's record then names what it ran
        plant = plant.replace(**{"equipment.integrator": spec.integrator})
    fb_desc = getattr(ctrl.feedback, "describe", None)
    meta = {"tags": dict(spec.tags), "k": spec.k, "plant": plant.name,
            "mismatch": spec.mismatch,
            "integrator": plant.equipment.integrator,
            "path": "fast" if fast else "reference",
            "feedback": fb_desc() if callable(fb_desc) else type(ctrl.feedback).__name__,
            "gains_source": ctrl.meta.get("gains_source")}
    run = closed_loop(spec.runner, plant, ctrl, spec.traj,
                      engine="fused" if fast else "reference", seed=spec.seed,
                      n_modes=spec.n_modes, label=spec.label, meta=meta, describe=False,
                      on_blowup="record")
    run.meta["params"] = spec.params.to_dict()
    return run


def warm_worker(params: Params) -> None:
    """Start-up work of a fresh helper process of a study (a spawned one,
    :func:`~viscoarm.studies.parallel.start_helpers`), or of the study's own process before it
    forks its helpers (they then start with it done): the study modules imported, the compiled
    loop loaded by a 0.4 s run of ``params``'s arm with the mechanical feedforward and one
    with a small learned one."""
    import numpy as np

    from . import autotune, generalisation, operator, paper_tables, refinement  # noqa: F401
    from ..learning.svr import SVRFeedforward
    from ..learning.feedforward import SVRFeedforwardController
    from ..trajectories import default_trajectory

    traj = default_trajectory(params, t_hold_before=0.05, t_move=0.3, t_hold_after=0.05)
    execute(RunSpec(params=params, traj=traj, feedforward="mechanical"))
    X = np.column_stack([traj.q, traj.qd, traj.qdd])
    model = SVRFeedforward(C=1.0).fit(X, np.column_stack([traj.qd[:, 0], traj.qdd[:, 1]]))
    execute(RunSpec(params=params, traj=traj, feedforward=SVRFeedforwardController(model)))
