"""The one recorder every engine fills: buffers of a run, its metadata, and the :class:`Run`.

The reference runner and the real-time loop fill it tick by tick (:meth:`Recorder.reading`,
:meth:`Recorder.step`); the fused compiled loop writes straight into its arrays. Whatever the
engine, :meth:`Recorder.finish` builds the :class:`~viscoarm.loop.run.Run` the same way: the hand
path through the forward kinematics, the reference hand path, and the metadata every run carries
(:func:`run_meta`). A tick that did not run stays NaN.
"""
from __future__ import annotations

import numpy as np

from .. import __version__
from ..dynamics.rigid import forward_kinematics
from .run import Run

#: controller parts that are signals of the estimator, not voltage components
_STATE_PARTS = ("q_est", "qd_est")


def runner_dt(traj) -> float:
    """The runner's tick [s]: the trajectory's sample spacing (0.01 s for a one-sample
    trajectory, the paper's sampling time)."""
    return float(traj.t[1] - traj.t[0]) if len(traj.t) > 1 else 0.01


def run_meta(traj, *, params=None, controller=None, seed=None, dt: float | None = None,
             counts_per_rev=None, label: str | None = None, device: str | None = None,
             describe: bool = True) -> dict:
    """The metadata every run records: ``version``, ``seed``, ``dt`` [s], ``n_steps``,
    ``trajectory``, ``counts_per_rev``, ``label``, ``device``, ``t_move`` [s] (when the
    trajectory has a movement window), ``params`` (the model the run's kinematics use) and
    ``controller`` (its ``describe()``, unless ``describe=False``)."""
    m = {"version": __version__, "seed": seed, "dt": runner_dt(traj) if dt is None else dt,
         "n_steps": len(traj.t), "trajectory": getattr(traj, "name", "trajectory")}
    if counts_per_rev is not None:
        m["counts_per_rev"] = [int(c) for c in counts_per_rev]
    m["label"] = label or getattr(controller, "label", "run")
    if device is not None:
        m["device"] = device
    tmeta = getattr(traj, "meta", None) or {}
    if "t_move" in tmeta:
        m["t_move"] = list(tmeta["t_move"])
    if params is not None:
        m["params"] = params.to_dict()
    desc = getattr(controller, "describe", None) if describe else None
    if callable(desc):
        m["controller"] = desc()
    return m


class Recorder:
    """Per-tick buffers of one run of ``n`` ticks along ``traj`` (all NaN until filled).

    Attributes
    ----------
    q, q_true, qd_est, volts, tau : ndarray (n, 2)
        Measured angle [rad], true angle [rad], velocity estimate [rad/s], commanded voltage
        [V], motor torque held over the tick [N m].
    status : ndarray of int64 (n,)
    counts : ndarray of int64 (n, 2) or None
        Raw encoder counts (``keep_counts=True``).
    parts : dict of ndarray (n, 2)
        Controller components [V], in the order first seen.
    modes : ndarray (n, n_modes) or None
        Modal tip deflections of link 2 [m] at each read (``Reading.info["modes"]`` of the
        simulated arm; None for a device that does not report them or a rigid arm).
    done : int
        Ticks recorded (the run is cut there if it ended early).
    """

    def __init__(self, traj, *, keep_counts: bool = False):
        self.traj = traj
        n = self.n = len(traj.t)
        self.q, self.q_true, self.qd_est, self.volts, self.tau = (np.full((n, 2), np.nan)
                                                                   for _ in range(5))
        self.status = np.zeros(n, dtype=np.int64)
        self.counts = np.zeros((n, 2), dtype=np.int64) if keep_counts else None
        self.parts: dict[str, np.ndarray] = {}
        self.modes: np.ndarray | None = None
        self.done = 0

    def modal(self, n_modes: int) -> np.ndarray:
        """The (n, n_modes) buffer of modal tip deflections [m] (created on first use; an
        engine that writes them directly asks for it)."""
        if self.modes is None or self.modes.shape[1] != n_modes:
            self.modes = np.full((self.n, int(n_modes)), np.nan)
        return self.modes

    def part(self, name: str) -> np.ndarray:
        """The (n, 2) buffer of controller part ``name`` (created on first use)."""
        buf = self.parts.get(name)
        if buf is None:
            buf = self.parts[name] = np.full((self.n, 2), np.nan)
        return buf

    def reading(self, k: int, q, reading) -> None:
        """Tick ``k``'s encoder angles ``q`` [rad] and its :class:`Reading` (status, counts and
        the simulation extras ``info["q_true"]``, ``info["tau"]``, the torque held over the
        previous tick)."""
        self.q[k] = q
        self.status[k] = reading.status
        if self.counts is not None:
            self.counts[k] = reading.counts
        info = reading.info if isinstance(reading.info, dict) else {}
        if "q_true" in info:
            self.q_true[k] = info["q_true"]
        modes = info.get("modes")
        if modes is not None and np.size(modes):
            self.modal(np.size(modes))[k] = modes
        if k > 0 and "tau" in info:
            self.tau[k - 1] = info["tau"]

    def last_reading(self, reading) -> None:
        """The reading after the last tick: the torque held over that tick."""
        info = reading.info if isinstance(reading.info, dict) else {}
        if "tau" in info and self.n:
            self.tau[self.n - 1] = info["tau"]

    def step(self, k: int, volts, parts: dict) -> None:
        """Tick ``k``'s command [V] and the controller's parts (voltage components [V], and
        ``qd_est`` [rad/s])."""
        self.volts[k] = volts
        for name, val in parts.items():
            if name not in _STATE_PARTS:
                self.part(name)[k] = val
        if "qd_est" in parts:
            self.qd_est[k] = parts["qd_est"]
        self.done = k + 1

    def finish(self, *, params=None, meta: dict | None = None, faults=None,
               cut: bool = False) -> Run:
        """The :class:`Run`: hand path ``forward_kinematics(q, params)`` [m] (NaN without
        ``params``), reference hand path (``traj.hand``, else through ``params``), ``meta`` as
        given, cut at :attr:`done` ticks if ``cut``."""
        traj = self.traj
        sl = slice(0, self.done if cut else self.n)
        q = self.q[sl]
        m = q.shape[0]
        hand = forward_kinematics(q, params) if params is not None else np.full((m, 2), np.nan)
        if getattr(traj, "hand", None) is not None:
            hand_ref = np.asarray(traj.hand, float)[sl]
        elif params is not None:
            hand_ref = forward_kinematics(np.asarray(traj.q, float)[sl], params)
        else:
            hand_ref = np.full((m, 2), np.nan)
        return Run(t=np.asarray(traj.t, float)[sl], ref=np.array(traj.q, float)[sl],
                   ref_qd=np.array(traj.qd, float)[sl], q=q, q_true=self.q_true[sl],
                   qd_est=self.qd_est[sl], volts=self.volts[sl],
                   parts={k: v[sl] for k, v in self.parts.items()}, tau=self.tau[sl],
                   hand=hand, hand_ref=hand_ref, status=self.status[sl],
                   faults=list(faults or []), meta=dict(meta or {}),
                   counts=None if self.counts is None else self.counts[sl],
                   modes=(None if self.modes is None or self.modes.shape[1] == 0
                          else self.modes[sl]))
