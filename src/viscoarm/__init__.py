"""viscoarm: human-like viscoelastic control of a two-link robot arm.

Reference implementation of "Nonlinear Intelligent Control of Two Link Robot Arm by
Considering Human Voluntary Components" (MDPI 2022). Data flows one way: parameters -> models
-> equipment and controllers -> loop -> studies -> report -> cli.

The main verbs are here, imported on first use (PEP 562), so that ``import viscoarm`` stays
light (no numba, scikit-learn, matplotlib or MuJoCo until a name needs them):

>>> import viscoarm as va
>>> p = va.load_params("paper")
>>> traj = va.default_trajectory(p)
>>> ctrl = va.make_controller(p, traj, feedforward="mechanical")
>>> run = va.simulate(p, ctrl, traj)
>>> run.rmse().shape                      # rad per link, paper eq. 60
(2,)
"""
from __future__ import annotations

import importlib as _importlib

__version__ = "0.1.0"

#: public name -> module that defines it
_API = {
    # parameters
    "Params": "viscoarm.params", "load_params": "viscoarm.params",
    "assumptions": "viscoarm.params",
    # trajectories
    "Trajectory": "viscoarm.trajectories", "default_trajectory": "viscoarm.trajectories",
    "reach": "viscoarm.trajectories", "curved_reach": "viscoarm.trajectories",
    "load_trajectory_csv": "viscoarm.trajectories",
    # equipment
    "SimulatedArm": "viscoarm.equipment.simulated",
    "check_equipment": "viscoarm.equipment.conformance",
    # control and learning
    "make_controller": "viscoarm.control.system", "ControlSystem": "viscoarm.control.system",
    "SVRFeedforward": "viscoarm.learning.svr", "load_model": "viscoarm.learning.modelfile",
    "save_model": "viscoarm.learning.modelfile",
    "train_feedforward": "viscoarm.learning.train",
    # the loop
    "Run": "viscoarm.loop.run", "simulate": "viscoarm.loop.engine",
    "run_closed_loop": "viscoarm.loop.reference", "run_realtime": "viscoarm.loop.realtime",
    # studies and the report
    "collect_training_data": "viscoarm.studies.training",
    "reproduce": "viscoarm.report.reproduce",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'viscoarm' has no attribute {name!r}")
    value = getattr(_importlib.import_module(module), name)
    globals()[name] = value          # the next access is a plain attribute
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))
