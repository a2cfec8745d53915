"""``viscoarm/Reach-v0`` and ``viscoarm/ReachFlexible-v0``: the reaching task as a Gymnasium
environment (observation, actions, reward: :mod:`viscoarm.envs.task`).

``Reach-v0`` is the paper preset with a rigid link 2 (at EI = 359 N m^2 the first mode is at
592 Hz clamped, 3.3 kHz with free joints, far above the 100 Hz loop); ``ReachFlexible-v0`` is
the ``flexible`` preset (EI = 0.359 N m^2, two modes, the first at 81 Hz with free joints)
integrated by ROS2 (the fast path for the flexible arm, :mod:`viscoarm.loop.fused`).
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .task import OBS_HIGH, ReachConfig, ReachTask


def observation_space() -> spaces.Box:
    """Box (10,) float64 with the bounds of :data:`viscoarm.envs.task.OBS_HIGH` (module
    docstring of :mod:`viscoarm.envs.task`)."""
    return spaces.Box(-OBS_HIGH, OBS_HIGH, dtype=np.float64)


def action_space() -> spaces.Box:
    """Box [-1, 1]^2 float32."""
    return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


class ReachEnv(gym.Env):
    """One arm reaching targets under the paper's controller, the agent acting each tick.

    Parameters
    ----------
    mode : {"residual", "volts", "impedance"}
        What the action does (:mod:`viscoarm.envs.task`).
    **settings
        Fields of :class:`~viscoarm.envs.task.ReachConfig` (``preset``, ``n_modes``,
        ``integrator``, ``k``, ``feedforward``, ``randomize_plant``, ``reach_range``, timings,
        reward constants).

    Examples
    --------
    >>> import gymnasium, numpy as np, viscoarm
    >>> env = gymnasium.make("viscoarm/Reach-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (10,)
    >>> obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    >>> bool(reward <= 0.0), terminated, truncated
    (True, False, False)
    """

    metadata = {"render_modes": []}

    def __init__(self, mode: str = "residual", **settings):
        self.config = ReachConfig(mode=mode, **settings).check()
        self.task = ReachTask(1, self.config)
        self.observation_space = observation_space()
        self.action_space = action_space()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        info = self.task.reset_slot(0, self.np_random, options)
        return self.task.observations()[0], info

    def step(self, action):
        t = self.task
        t.step(action)
        b = t.batch
        info = {"tick": int(b.tick[0]), "volts": b.volts[0].copy(), "q_true": b.q_true[0].copy()}
        return (t.obs[0].copy(), float(t.reward[0]), bool(t.terminated[0]),
                bool(t.truncated[0]), info)
