"""Gymnasium environments (extra ``[gym]``): ``viscoarm/Reach-v0`` (rigid link 2) and
``viscoarm/ReachFlexible-v0`` (flexible link 2), single and native vector.

- :mod:`.task`: the reaching task for N arms (observation, actions, reward, resets);
- :mod:`.reach`: :class:`ReachEnv` (``gymnasium.make``);
- :mod:`.vector`: :class:`ReachVectorEnv` (``gymnasium.make_vec``, one compiled call per step);
- :mod:`.registration`: :func:`register_envs`.

The submodules import Gymnasium; this package file does not.
"""
