"""The native vector environment: N reaching arms in one compiled call per step
(``gymnasium.make_vec("viscoarm/Reach-v0", num_envs=N)``).

Equal to N :class:`~viscoarm.envs.reach.ReachEnv` run side by side to round-off (the same
kernel; tests to 1e-12): sub-environment i is seeded ``seed + i`` as Gymnasium's own vector
environments do, and a finished sub-environment is reset on the *next* step (autoreset mode
``NEXT_STEP``: that step ignores its action and returns the first observation of the new
episode with reward 0).
"""
from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..errors import ParameterError, expect
from .reach import action_space, observation_space
from .task import ReachConfig, ReachTask


class ReachVectorEnv(VectorEnv):
    """N independent reaching arms (:mod:`viscoarm.envs.task`) stepped together.

    Parameters
    ----------
    num_envs : int
    mode : str
        As for :class:`~viscoarm.envs.reach.ReachEnv`.
    **settings
        Fields of :class:`~viscoarm.envs.task.ReachConfig`.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, mode: str = "residual", **settings):
        expect(isinstance(num_envs, (int, np.integer)) and num_envs >= 1, "num_envs",
               "an integer >= 1", num_envs, ParameterError)
        self.num_envs = int(num_envs)
        self.config = ReachConfig(mode=mode, **settings).check()
        self.task = ReachTask(self.num_envs, self.config)
        self.single_observation_space = observation_space()
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs = [seeding.np_random()[0] for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed=None, options: dict | None = None):
        if seed is not None:
            seeds = ([seed + i for i in range(self.num_envs)] if isinstance(seed, int)
                     else list(seed))
            expect(len(seeds) == self.num_envs, "seed", f"an int or {self.num_envs} seeds",
                   seed, ParameterError)
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        infos = self.task.reset_slots(np.arange(self.num_envs), self._rngs, options)
        self._autoreset[:] = False
        return self.task.observations(), {"target": np.array([d["target"] for d in infos])}

    def step(self, actions):
        again = self._autoreset.copy()
        if again.any():
            idx = np.nonzero(again)[0]
            self.task.reset_slots(idx, [self._rngs[i] for i in idx])
        t = self.task
        t.step(actions, skip=again if again.any() else None)
        self._autoreset = t.terminated | t.truncated
        b = t.batch
        info = {"tick": b.tick.astype(np.int64), "volts": b.volts.copy()}
        return t.obs.copy(), t.reward.copy(), t.terminated.copy(), t.truncated.copy(), info
