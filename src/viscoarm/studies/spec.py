"""One closed-loop experiment as data: :class:`RunSpec`, and :func:`execute` that runs it.

A spec is picklable, so sweeps send specs to joblib workers or a Dask cluster
(:func:`viscoarm.studies.parallel.run_tasks`). The plant can differ from the controller's
model (``plant_params``), which is how model mismatch is studied: the controller, its nominal
model and the mechanical feedforward are always built from ``params``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..params import Params
from ..control.system import DEFAULT_K
from ..loop.engine import simulate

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
    integrator : {"rk4", "ros2"}, optional
        Integrator of the simulated arm (default: the plant's ``equipment.integrator``): RK4,
        the reference, or ROS2 at ``max_step``, the fast path for the flexible arm
        (:mod:`viscoarm.loop.fused`).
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

    def replace(self, **kw) -> "RunSpec":
        return dataclasses.replace(self, **kw)


def execute(spec: RunSpec, *, fast: bool = True):
    """Run ``spec`` on the simulated equipment and return the :class:`Run`.

    Through :func:`viscoarm.loop.engine.simulate`: ``fast=True`` the fused compiled loop (the
    same numbers as the reference engine to 1e-9 with either integrator, tested), ``fast=False``
    the reference engine (the runner driving a ``SimulatedArm`` through the I/O protocol). A
    blown-up state is recorded in ``run.faults``, not raised (a sweep goes on).
    ``run.meta["feedback"]`` records the feedback gains used ([N m/rad], [N m s/rad]) and
    ``run.meta["gains_source"]`` where they came from (default gains or ``"user"``).
    """
    from ..control.system import make_controller

    ctrl = make_controller(spec.params, spec.traj, feedforward=spec.feedforward,
                           feedback=spec.feedback, k=spec.k, R=spec.R, D=spec.D)
    plant = spec.plant_params or spec.params
    if spec.integrator is not None:          # the run's record then names what it ran
        plant = plant.replace(**{"equipment.integrator": spec.integrator})
    fb_desc = getattr(ctrl.feedback, "describe", None)
    meta = {"tags": dict(spec.tags), "k": spec.k, "plant": plant.name,
            "integrator": plant.equipment.integrator,
            "path": "fast" if fast else "reference",
            "feedback": fb_desc() if callable(fb_desc) else type(ctrl.feedback).__name__,
            "gains_source": ctrl.meta.get("gains_source")}
    run = simulate(plant, ctrl, spec.traj, engine="fused" if fast else "reference",
                   seed=spec.seed, n_modes=spec.n_modes, label=spec.label, meta=meta,
                   describe=False, on_blowup="record")
    run.meta["params"] = spec.params.to_dict()
    return run


def warm_worker(params: Params) -> None:
    """Start-up work of a fresh helper process of a study (a spawned one,
    :func:`~viscoarm.studies.parallel.start_helpers`): the study modules imported, the compiled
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
