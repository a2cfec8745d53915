"""N closed loops on N simulated arms, advanced one tick at a time by one compiled call.

Where :func:`viscoarm.loop.fused.fast_run` runs a whole run in one call, :class:`BatchLoop`
stops after every tick so that something outside (an agent of the Gymnasium environment
:mod:`viscoarm.envs`) can act on each tick: replace the command (``"volts"``), add to it
(``"residual"``) or scale the feedback gains (``"impedance"``). Each slot holds its own plant
(:func:`~viscoarm.loop.fused.pack_plant`: a parameter set, e.g. drawn for domain
randomisation), controller and reference (:func:`~viscoarm.loop.fused.pack_controller`) and
pre-drawn encoder noise, and all slots step in one call of
:func:`viscoarm.loop.batch_kernel.tick_many`.

The arithmetic is the fused loop's: a slot run to the end of its reference with a zero
residual gives ``fast_run``'s run (commands, angles, estimates) bit for bit, and so the
reference runner's to 1e-9 (tests).
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError, expect
from . import batch_kernel as BK
from .fused import EQP_SIZE, ControllerPack, PlantPack


class BatchLoop:
    """``n_slots`` closed loops stepped together (module docstring).

    Parameters
    ----------
    n_slots : int
        Number of loops N (>= 1).

    Attributes (views, after the first :meth:`load`)
    ------------------------------------------------
    q_meas : ndarray (N, 2)
        Encoder angles of the current tick [rad].
    qd_est : ndarray (N, 2)
        The controller's velocity estimate of the current tick [rad/s].
    tick : ndarray (N,)
        The current tick k of each slot (float; n when its reference is used up).
    flag : ndarray (N,)
        0 running, 1 blown-up state (the slot no longer advances).
    """

    def __init__(self, n_slots: int):
        expect(isinstance(n_slots, (int, np.integer)) and n_slots >= 1, "n_slots",
               "an integer >= 1", n_slots, ParameterError)
        self.n = int(n_slots)
        self._a = None

    # -- setting up ----------------------------------------------------------------------
    def _allocate(self, plant: PlantPack, ctrl: ControllerPack, n_ticks: int) -> None:
        N, m = self.n, 2 * plant.dof
        self._a = a = {
            "X": np.zeros((N, m)), "C": np.zeros((N, plant.consts.size)),
            "FR": np.zeros((N, 5)), "FRJ": np.zeros((N, 5)), "EQ": np.zeros((N, EQP_SIZE)),
            "NS": np.ones((N, n_ticks), np.int64), "CTL": np.zeros((N, ctrl.ctl.size)),
            "RQ": np.zeros((N, n_ticks, 2)), "RQD": np.zeros((N, n_ticks, 2)),
            "PLAN": np.zeros((N, n_ticks, 2)), "NO": np.zeros((N, n_ticks + 1, 2)),
            "SB": np.zeros((N,) + ctrl.Sb.shape), "SA": np.zeros((N,) + ctrl.Sa.shape),
            "SPB": np.zeros((N,) + ctrl.SPb.shape), "SPA": np.zeros((N,) + ctrl.SPa.shape),
            "ZS": np.zeros((N, 2, ctrl.Sb.shape[1] - 1)),
            "ZSP": np.zeros((N, 2, ctrl.SPb.shape[1] - 1)), "UL": np.zeros((N, 2)),
            "ST": np.zeros((N, BK.STATE_SIZE))}
        a["ST"][:, 9] = 1.0                  # not loaded: does not advance
        self._args = tuple(a[key] for key in ("X", "C", "FR", "FRJ", "EQ", "NS", "CTL", "RQ",
                                              "RQD", "PLAN", "NO", "SB", "SA", "SPB", "SPA",
                                              "ZS", "ZSP", "UL", "ST"))
        a["SA"][:] = 1.0
        a["SPA"][:] = 1.0
        self.volts = np.zeros((N, 2))
        self.q_true = np.zeros((N, 2))
        self.n_ticks = n_ticks
        self.dof = plant.dof

    def load(self, i: int, plant: PlantPack, ctrl: ControllerPack, traj, noise, q0=None) -> None:
        """Put slot ``i`` at rest at ``q0`` [rad] (default ``traj.q[0]``) on ``plant`` with the
        controller ``ctrl`` (packed for ``traj``) and the encoder noise ``noise`` [counts]
        (n + 1, 2), and read tick 0. Every slot must have the same number of ticks, modes and
        operator filter orders as the first one loaded."""
        n = len(traj.t)
        noise = np.asarray(noise, float)
        expect(noise.shape == (n + 1, 2), "noise", f"an array of shape ({n + 1}, 2) [counts]",
               noise.shape, ParameterError)
        if self._a is None:
            self._allocate(plant, ctrl, n)
        a = self._a
        expect(n == self.n_ticks and plant.dof == self.dof
               and ctrl.Sb.shape == a["SB"].shape[1:] and ctrl.SPb.shape == a["SPB"].shape[1:],
               "slot", f"{self.n_ticks} ticks, dof {self.dof} and the first slot's operator",
               f"{n} ticks, dof {plant.dof}", ParameterError)
        q0 = np.asarray(traj.q[0] if q0 is None else q0, float)
        a["X"][i] = 0.0
        a["X"][i, :2] = q0
        a["C"][i] = plant.consts
        a["FR"][i] = plant.fric
        a["FRJ"][i] = plant.fric_j
        a["EQ"][i] = plant.eqp
        a["NS"][i] = plant.nsub(n, float(plant.eqp[22]))
        a["CTL"][i] = ctrl.ctl
        a["RQ"][i] = traj.q
        a["RQD"][i] = traj.qd
        a["PLAN"][i] = ctrl.plan
        a["NO"][i] = noise
        for key, val in (("SB", ctrl.Sb), ("SA", ctrl.Sa), ("SPB", ctrl.SPb), ("SPA", ctrl.SPa)):
            a[key][i] = val
        a["ZS"][i] = 0.0
        a["ZSP"][i] = 0.0
        a["UL"][i] = ctrl.u_limit
        st = a["ST"][i]
        st[:] = 0.0
        st[0:2] = q0                          # the estimator starts at rest at q0
        st[12:14] = q0                        # the operator's reference posture
        BK.first_read(int(i), a["X"], a["EQ"], a["NO"], a["CTL"], a["ST"])

    def load_many(self, slots, plants, ctrl: ControllerPack, plans, ref_q, ref_qd, noise,
                  q0=None) -> None:
        """:meth:`load` of several slots at once: ``slots`` (M,) indices, ``plants`` a
        :class:`PlantPack` or M of them, ``ctrl`` the controller pack whose gains and
        operator every slot uses, with per-slot feedforward ``plans`` (M, n, 2) [V],
        references ``ref_q`` [rad], ``ref_qd`` [rad/s] (M, n, 2), ``noise`` (M, n + 1, 2)
        [counts] and start postures ``q0`` (M, 2) [rad] (default ``ref_q[:, 0]``)."""
        slots = np.asarray(slots, np.int64).reshape(-1)
        M = slots.size
        ref_q = np.asarray(ref_q, float)
        n = ref_q.shape[1]
        if isinstance(plants, PlantPack):
            plants = [plants] * M
        first = plants[0]
        if self._a is None:
            self._allocate(first, ctrl, n)
        a = self._a
        expect(ref_q.shape == (M, n, 2) and n == self.n_ticks
               and np.shape(noise) == (M, n + 1, 2) and np.shape(plans) == (M, n, 2)
               and all(p.dof == self.dof for p in plants)
               and ctrl.Sb.shape == a["SB"].shape[1:] and ctrl.SPb.shape == a["SPB"].shape[1:],
               "slots", f"{M} references of {self.n_ticks} ticks, noise and plans alike, dof "
               f"{self.dof}", f"shapes {ref_q.shape}, {np.shape(noise)}, {np.shape(plans)}",
               ParameterError)
        q0 = ref_q[:, 0] if q0 is None else np.asarray(q0, float).reshape(M, 2)
        a["X"][slots] = 0.0
        a["X"][slots, :2] = q0
        if all(p is first for p in plants):          # one plant: broadcast
            groups = [(slots, first)]
        else:
            groups = [(np.array([i]), p) for i, p in zip(slots, plants)]
        for idx, p in groups:
            a["C"][idx] = p.consts
            a["FR"][idx] = p.fric
            a["FRJ"][idx] = p.fric_j
            a["EQ"][idx] = p.eqp
            a["NS"][idx] = p.nsub(n, float(p.eqp[22]))
        a["CTL"][slots] = ctrl.ctl
        a["RQ"][slots] = ref_q
        a["RQD"][slots] = ref_qd
        a["PLAN"][slots] = plans
        a["NO"][slots] = noise
        a["SB"][slots] = ctrl.Sb
        a["SA"][slots] = ctrl.Sa
        a["SPB"][slots] = ctrl.SPb
        a["SPA"][slots] = ctrl.SPa
        a["ZS"][slots] = 0.0
        a["ZSP"][slots] = 0.0
        a["UL"][slots] = ctrl.u_limit
        st = a["ST"]
        st[slots] = 0.0
        st[slots, 0:2] = q0
        st[slots, 12:14] = q0
        BK.first_read_many(slots, a["X"], a["EQ"], a["NO"], a["CTL"], a["ST"])

    # -- running -------------------------------------------------------------------------
    def step(self, mode: str, action) -> None:
        """One tick of every running slot: ``mode`` in ``"volts"`` (``action`` = command
        [V]), ``"residual"`` (added to the controller's command [V]) or ``"impedance"``
        (factors on R and D [-]); ``action`` (N, 2). The applied commands are in
        :attr:`volts` [V] and the true angles after the tick in :attr:`q_true` [rad]."""
        a = self._a
        if a is None:
            raise ParameterError("BatchLoop.step: expected load() of every slot first, got none")
        code = BK.MODE_CODES.get(mode)
        if code is None:
            raise ParameterError(f"mode: expected one of {', '.join(BK.MODE_CODES)}, got {mode!r}")
        act = np.ascontiguousarray(action, dtype=np.float64).reshape(self.n, 2)
        BK.tick_many(*self._args, code, act, self.volts, self.q_true)

    @property
    def q_meas(self) -> np.ndarray:
        return self._a["ST"][:, 10:12]

    @property
    def qd_est(self) -> np.ndarray:
        return self._a["ST"][:, 2:4]

    @property
    def tick(self) -> np.ndarray:
        return self._a["ST"][:, 5]

    @property
    def flag(self) -> np.ndarray:
        return self._a["ST"][:, 9]

    @property
    def status(self) -> np.ndarray:
        return self._a["ST"][:, 8]

    @property
    def state(self) -> np.ndarray:
        """True states of the arms (N, 2 dof) [rad, m, rad/s, m/s] (a view)."""
        return self._a["X"]

    @property
    def reference(self) -> tuple[np.ndarray, np.ndarray]:
        """The references ``(q, qd)`` of every slot, (N, n, 2) each [rad, rad/s]."""
        return self._a["RQ"], self._a["RQD"]
