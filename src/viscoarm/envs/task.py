"""The reaching task behind the Gymnasium environments, for N arms at once (:class:`ReachTask`).

One episode: from the start posture (30 deg, 90 deg) the hand reaches a target ``d`` away along
a straight line, minimum jerk (:func:`viscoarm.trajectories.reach`), after a hold, then holds.
The arm is the simulated equipment of the preset (or a plant drawn from the Monte Carlo
distribution, :func:`viscoarm.studies.montecarlo.sampling.sample_plant`: domain
randomisation); the paper's controller (viscoelastic feedback, mechanical-model feedforward,
operator loop with k = 0.3) runs beside it on the *nominal* model, and the agent acts each
tick in one of three modes (:data:`MODES`). All N arms advance in one compiled call
(:class:`viscoarm.loop.batch.BatchLoop`).

Observation (10,), float64: encoder angles ``q`` [rad] (2), the controller's velocity estimate
``qd_est`` [rad/s] (2), the reference ``q_ref`` [rad], ``qd_ref`` [rad/s], ``qdd_ref``
[rad/s^2] (2 each) of the current tick (the last sample once the reference is used up), clipped
to :data:`OBS_HIGH` (reached only by a state that blows up).

Action (2,), float32 in [-1, 1] (clipped), per joint:

- ``"volts"``: the command ``v = a * da_range`` [V] (the controller is not applied);
- ``"residual"``: ``v = clip(v_paper + a * RESIDUAL_RANGE)`` [V], added to the paper
  controller's command (a = 0: exactly the paper's controller);
- ``"impedance"``: the controller with ``R`` scaled by ``IMPEDANCE_RANGE ** a[0]`` and ``D``
  by ``IMPEDANCE_RANGE ** a[1]`` (a = 0: the paper's controller).

Reward of a tick (the command ``v`` of tick k, the error after it, ``e = q_ref - q`` at k + 1)::

    r = -( |e|^2 / ERROR_SCALE^2 + EFFORT_WEIGHT |v|^2 / da_range^2 )

An episode ends ``truncated`` when the reference is used up and ``terminated`` when a joint
leaves its range (``arm.q_min``, ``arm.q_max``: the arm would hit its stop) or the simulated
state blows up.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import ParameterError, expect
from ..loop.batch_kernel import MODE_CODES
from ._kernel import env_step, env_step_threads, signals
from .reaches import straight_reaches


class _References:
    """What a feedforward's ``plan`` reads of a trajectory, for M references at once."""

    def __init__(self, t, q, qd, qdd):
        self.t, self.q, self.qd, self.qdd = t, q, qd, qdd

MODES = ("volts", "residual", "impedance")

#: Error scale of the reward [rad]; assumed: 10 mrad, the order of the paper's tracking RMSE.
ERROR_SCALE = 0.01
#: Weight of the effort term of the reward [-]; assumed: 1 V^2 per joint costs as much as
#: 1 mrad^2 of error per joint (0.01 * 1/100 = (0.001/0.01)^2).
EFFORT_WEIGHT = 0.01
#: Largest residual command [V] (action 1 in ``"residual"`` mode); assumed: about the size of
#: the paper controller's own commands on the default reach (2.5 V at the elbow).
RESIDUAL_RANGE = 2.0
#: Largest factor on R and D (action +-1 in ``"impedance"`` mode gives factors 4 and 1/4);
#: assumed: the human arm's stiffness varies about twofold over a movement (REFERENCE.md
#: section 3), 4 leaves room beyond; the viscoelastic loop's elbow loses stability at 5.2.
IMPEDANCE_RANGE = 4.0
#: Hand displacement of a reach drawn at reset [m]; assumed: 2-8 cm in any direction, around
#: the default 8.5 cm reach, inside the workspace and away from the singularity.
REACH_RANGE = (0.02, 0.08)
#: Bounds of the observation: 2 pi rad, 1000 rad/s, 2 pi rad, 100 rad/s, 1e4 rad/s^2 (far
#: beyond the joint ranges, 10 rad/s speed limits and the reaches' accelerations).
OBS_HIGH = np.array([2 * np.pi] * 2 + [1e3] * 2 + [2 * np.pi] * 2 + [1e2] * 2 + [1e4] * 2)
#: Timing of a reach [s]: hold, movement, hold; assumed (2 s, 201 ticks: short episodes).
T_HOLD_BEFORE, T_MOVE, T_HOLD_AFTER = 0.2, 1.0, 0.8


#: Slots from which a vector step runs on numba's threads (one chunk of slots per thread;
#: the same numbers to the bit, tested). Measured on the project's 2-core machine, idle: two
#: threads 1.1-1.5x one from 96 to 256 slots, 0.8x at 64 (the threads' hand-over costs more
#: than they save); on a loaded machine threads do not pay (0.3x at 256 with both cores busy).
THREAD_MIN_ENVS = 96


def step_threads(n_envs: int) -> int:
    """Threads of a step of ``n_envs`` slots: numba's thread count (``NUMBA_NUM_THREADS``,
    ``numba.set_num_threads``; the cores by default) from :data:`THREAD_MIN_ENVS` slots on,
    else 1."""
    if n_envs < THREAD_MIN_ENVS:
        return 1
    import numba
    return max(1, min(int(numba.get_num_threads()), n_envs))


@dataclasses.dataclass(frozen=True)
class ReachConfig:
    """Settings of a reaching task (all SI).

    Attributes
    ----------
    preset : str
        Preset name or TOML file of the arm ("paper": one mode of link 2 at EI = 359 N m^2).
    n_modes : int or None
        Retained modes of the simulated link 2 (None: the preset's; 0: rigid).
    integrator : str or None
        ``"exp4"``, ``"rk4"`` or ``"ros2"`` (None: the preset's, exp4 in the shipped ones).
    mode : str
        One of :data:`MODES`.
    k : float or None
        Operator design parameter of the paper's controller (None: no operator loop).
    feedforward : str
        ``"mechanical"`` or ``"none"``.
    randomize_plant : bool
        Draw the simulated arm from the Monte Carlo distribution at every reset (the
        controller keeps the nominal model); ``reset(options={"randomize_plant": ...})``
        overrides it for one episode.
    reach_range : (float, float)
        Range of the hand displacement [m].
    t_hold_before, t_move, t_hold_after : float
        Timing of a reach [s].
    error_scale, effort_weight : float
        Reward constants [rad], [-].
    residual_range, impedance_range : float
        Action scales [V], [-].
    """

    preset: str = "paper"
    n_modes: int | None = 0
    integrator: str | None = None
    mode: str = "residual"
    k: float | None = 0.3
    feedforward: str = "mechanical"
    randomize_plant: bool = False
    reach_range: tuple = REACH_RANGE
    t_hold_before: float = T_HOLD_BEFORE
    t_move: float = T_MOVE
    t_hold_after: float = T_HOLD_AFTER
    error_scale: float = ERROR_SCALE
    effort_weight: float = EFFORT_WEIGHT
    residual_range: float = RESIDUAL_RANGE
    impedance_range: float = IMPEDANCE_RANGE

    def check(self) -> "ReachConfig":
        """The configuration, or a :class:`ParameterError` naming the bad setting."""
        expect(self.mode in MODES, "mode", " or ".join(MODES), self.mode, ParameterError)
        expect(self.feedforward in ("mechanical", "none"), "feedforward",
               "'mechanical' or 'none'", self.feedforward, ParameterError)
        expect(self.k is None or (isinstance(self.k, (int, float)) and 0.0 <= self.k < 1.0),
               "k", "a number in [0, 1) or None", self.k, ParameterError)
        lo, hi = (tuple(self.reach_range) + (None, None))[:2]
        ok = all(isinstance(x, (int, float)) and math.isfinite(x) for x in (lo, hi))
        expect(ok and 0 < lo <= hi, "reach_range", "two lengths 0 < low <= high [m]",
               self.reach_range, ParameterError)
        for nm in ("error_scale", "residual_range", "impedance_range", "t_move"):
            v = getattr(self, nm)
            expect(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, nm,
                   "a positive number", v, ParameterError)
        expect(self.impedance_range >= 1.0, "impedance_range", "a factor >= 1",
               self.impedance_range, ParameterError)
        for nm in ("effort_weight", "t_hold_before", "t_hold_after"):
            v = getattr(self, nm)
            expect(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0, nm,
                   "a number >= 0", v, ParameterError)
        return self


class ReachTask:
    """N reaching episodes on N simulated arms, stepped together (module docstring).

    Parameters
    ----------
    n_envs : int
    config : ReachConfig
    """

    def __init__(self, n_envs: int, config: ReachConfig):
        from ..control.system import make_controller
        from ..dynamics.validation import check_arm
        from ..loop.batch import BatchLoop
        from ..loop.fused import pack_controller, pack_plant
        from ..params import load_params
        from ..trajectories import Q_START, reach

        self.config = cfg = config.check()
        self.params = p = check_arm(load_params(cfg.preset))
        self.n_envs = int(n_envs)
        self.q_start = np.asarray(Q_START, float)
        self._pack_plant = pack_plant
        self.nominal_plant = pack_plant(p, n_modes=cfg.n_modes, integrator=cfg.integrator)
        c = cfg
        traj = reach(p, self.q_start, (0.04, 0.04), c.t_move, t_hold_before=c.t_hold_before,
                     t_hold_after=c.t_hold_after, name="reach")
        self.n_ticks = len(traj.t)
        self._ctrl = make_controller(p, traj, feedforward=cfg.feedforward, k=cfg.k)
        self._template = pack_controller(self._ctrl, traj, describe=False)
        self.batch = BatchLoop(self.n_envs)
        self.qdd_ref = np.zeros((self.n_envs, self.n_ticks, 2))
        self.displacement = np.zeros((self.n_envs, 2))
        self.da_range = float(p.equipment.da_range)
        self.q_lo = np.asarray(p.arm.q_min, float)
        self.q_hi = np.asarray(p.arm.q_max, float)
        self._mc = None
        self.obs = np.zeros((self.n_envs, 10))
        self.reward = np.zeros(self.n_envs)
        self.terminated = np.zeros(self.n_envs, dtype=bool)
        self.truncated = np.zeros(self.n_envs, dtype=bool)
        self._no_skip = np.zeros(self.n_envs, dtype=bool)
        self._mode = MODE_CODES[cfg.mode]
        self._act_scale = float(self.da_range if cfg.mode == "volts" else cfg.residual_range)
        self.reset_slots(range(self.n_envs), [np.random.default_rng(0)] * self.n_envs,
                         {"target": (0.04, 0.04), "noise_seed": 0})   # every slot at rest

    # -- episodes ------------------------------------------------------------------------
    def _plant(self, rng):
        if self._mc is None:
            from ..studies.montecarlo.config import load_config
            self._mc = load_config()
        from ..studies.montecarlo.sampling import sample_plant
        p, _, _ = sample_plant(self.params, self._mc, int(rng.integers(0, 2**63 - 1)), 0)
        return self._pack_plant(p, n_modes=self.config.n_modes,
                                integrator=self.config.integrator)

    def reset_slot(self, i: int, rng: np.random.Generator, options: dict | None = None) -> dict:
        """:meth:`reset_slots` of one slot; returns its info."""
        return self.reset_slots([i], [rng], options)[0]

    def reset_slots(self, slots, rngs, options: dict | None = None) -> list[dict]:
        """Start new episodes in ``slots``, slot ``slots[j]`` drawing from ``rngs[j]``
        (a reach, a plant if randomised, the encoder noise, in that order); ``options``
        (for all of them): ``"target"`` (dx, dy) [m] instead of a drawn reach,
        ``"randomize_plant"`` (bool), ``"noise_seed"`` (int: the encoder noise drawn as
        ``viscoarm.simulate(seed=...)`` draws it, instead of from the generator). Returns the
        episodes' infos."""
        options = dict(options or {})
        unknown = set(options) - {"target", "randomize_plant", "noise_seed"}
        expect(not unknown, "options", "keys from target, randomize_plant, noise_seed",
               sorted(unknown), ParameterError)
        target = options.get("target")
        if target is not None:
            try:
                d_fixed = np.array(target, dtype=float).reshape(2)
            except (TypeError, ValueError):
                d_fixed = np.array([np.nan, np.nan])
            expect(bool(np.all(np.isfinite(d_fixed))), "options['target']",
                   "a hand displacement (dx, dy) [m]", target, ParameterError)
        seed = options.get("noise_seed")
        if seed is not None:
            expect(isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
                   and seed >= 0, "options['noise_seed']", "an integer >= 0", seed,
                   ParameterError)
        randomize = bool(options.get("randomize_plant", self.config.randomize_plant))
        lo, hi = self.config.reach_range
        n = self.n_ticks
        D, plants, noises = [], [], []
        for rng in rngs:
            if target is None:
                ang = rng.uniform(0.0, 2.0 * math.pi)
                dist = rng.uniform(lo, hi)
                D.append(dist * np.array([math.cos(ang), math.sin(ang)]))
            else:
                D.append(d_fixed)
            plant = self._plant(rng) if randomize else self.nominal_plant
            plants.append(plant)
            noises.append(plant.noise(int(seed), n) if seed is not None
                          else rng.standard_normal((n + 1, 2)) * plant.noise_std)
        D = np.array(D)
        c = self.config
        t, q, qd, qdd = straight_reaches(self.params, self.q_start, D, c.t_move,
                                         t_hold_before=c.t_hold_before,
                                         t_hold_after=c.t_hold_after)
        ff = self._ctrl.feedforward
        plans = np.broadcast_to(ff.plan(_References(t, q, qd, qdd)), q.shape)
        self.batch.load_many(slots, plants, self._template, plans, q, qd, np.array(noises))
        self.qdd_ref[slots] = qdd
        self.displacement[slots] = D
        return [{"target": d.tolist(), "randomized_plant": randomize} for d in D]

    # -- signals -------------------------------------------------------------------------
    def observations(self) -> np.ndarray:
        """(N, 10) float64: q, qd_est, q_ref, qd_ref, qdd_ref (module docstring), a copy."""
        self._signals(np.ones(self.n_envs, dtype=bool))
        return self.obs.copy()

    def _signals(self, skip) -> None:
        b = self.batch
        rq, rqd = b.reference
        signals(b._a["ST"], b.q_true, b.volts, rq, rqd, self.qdd_ref, skip, self.q_lo,
                self.q_hi, OBS_HIGH, self.config.error_scale, self.config.effort_weight,
                self.da_range, self.obs, self.reward, self.terminated, self.truncated)

    def actions(self, action) -> np.ndarray:
        """The agent's actions (N, 2) in [-1, 1] (clipped) in the mode's units."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(self.n_envs, 2), -1.0, 1.0)
        mode = self.config.mode
        if mode == "volts":
            return a * self.da_range
        if mode == "residual":
            return a * self.config.residual_range
        return self.config.impedance_range ** a

    def step(self, action, skip=None):
        """One tick of every running slot (``skip``: a bool mask (N,) of slots left as they
        are), in one compiled call; then :attr:`obs` (N, 10), :attr:`reward`,
        :attr:`terminated`, :attr:`truncated` (N,) hold the tick's signals (the task's own
        buffers)."""
        a = np.asarray(action)
        if a.dtype != np.float32 and a.dtype != np.float64:
            a = a.astype(np.float64)
        a = a.reshape(self.n_envs, 2)
        b = self.batch
        c = self.config
        args = (*b._args, self._mode, a, self._act_scale, float(c.impedance_range),
                self._no_skip if skip is None else skip, b.volts, b.q_true, self.qdd_ref,
                self.q_lo, self.q_hi, OBS_HIGH, float(c.error_scale), float(c.effort_weight),
                self.da_range, self.obs, self.reward, self.terminated, self.truncated)
        threads = step_threads(self.n_envs)
        if threads > 1:
            env_step_threads(*args, threads)
        else:
            env_step(*args)
