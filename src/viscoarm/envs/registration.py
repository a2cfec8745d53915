"""Registers the viscoarm environments with Gymnasium (:func:`register_envs`).

Called by ``import viscoarm`` when Gymnasium is (or later gets) imported, and by Gymnasium's
plugin entry point ``gymnasium.envs`` (``pyproject.toml``) in the Gymnasium versions that read
it (0.26-0.29; 1.x dropped plugins). This module imports nothing of viscoarm: registering is
cheap, the environments are loaded by their entry-point strings on ``gymnasium.make``.
"""
from __future__ import annotations

#: id -> keyword arguments of the environment
ENVS = {
    "viscoarm/Reach-v0": {},
    "viscoarm/ReachFlexible-v0": {"preset": "flexible", "n_modes": None, "integrator": "ros2"},
}


def register_envs() -> None:
    """Register every environment of :data:`ENVS` that is not registered yet."""
    from gymnasium.envs.registration import register, registry
    for env_id, kwargs in ENVS.items():
        if env_id in registry:
            continue
        try:
            register(id=env_id, entry_point="viscoarm.envs.reach:ReachEnv",
                     vector_entry_point="viscoarm.envs.vector:ReachVectorEnv",
                     kwargs=dict(kwargs))
        except TypeError:        # Gymnasium < 1.0: no vector entry points (nor make_vec)
            register(id=env_id, entry_point="viscoarm.envs.reach:ReachEnv", kwargs=dict(kwargs))
