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


# ---- Gymnasium environments: registered without importing Gymnasium -------------------------
# ``gymnasium.make("viscoarm/Reach-v0")`` works after ``import viscoarm``: if Gymnasium is
# loaded already the environments are registered now, else right after Gymnasium finishes
# loading (a one-shot import hook; Gymnasium >= 1.0 has no plugin entry points). The
# registration module imports nothing of viscoarm (viscoarm.envs.registration).
def _register_envs() -> None:
    _importlib.import_module("viscoarm.envs.registration").register_envs()


class _RegisterAfterGymnasium:
    """Meta-path finder that lets the real finders load ``gymnasium`` and registers the
    environments once that module has executed; removes itself on first use."""

    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium":
            return None
        import sys
        from importlib.util import find_spec
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        spec = find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        spec.loader = _ThenRegister(spec.loader)
        return spec


class _ThenRegister:
    """Loader wrapper: the real loader's module, then :func:`_register_envs`."""

    def __init__(self, loader):
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        self._loader.exec_module(module)
        _register_envs()

    def __getattr__(self, name):
        return getattr(self._loader, name)


def _hook_gymnasium() -> None:
    import sys
    if "gymnasium.envs.registration" in sys.modules:
        _register_envs()
    elif "gymnasium" not in sys.modules:
        sys.meta_path.insert(0, _RegisterAfterGymnasium())


_hook_gymnasium()
