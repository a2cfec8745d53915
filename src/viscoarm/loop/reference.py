"""The closed-loop runner: any controller against any device behind the I/O protocol.

At each tick k (t_k = k dt, dt = the controller sampling time, 0.01 s in the paper)::

    reading = device.read()                      # counts at t_k
    q = counts_to_angle(reading.counts)
    volts, parts = controller.step(k, q)         # compute u_k
    device.write(volts)                          # held (zero-order hold) over [t_k, t_k+1)
    device.wait_until(t_k+1)

The runner never touches the device's internals: what works here works on the UDP bridge to a
real arm. Simulation extras (true angle, motor torque) are read from ``Reading.info`` if present.
"""
from __future__ import annotations

import time

import numpy as np

from .. import __version__
from ..dynamics.rigid import forward_kinematics
from ..equipment.protocol import counts_to_angle
from .run import Run


def run_closed_loop(device, controller, traj, *, params=None, seed: int | None = 0,
                    q0=None, label: str | None = None, meta: dict | None = None) -> Run:
    """Run ``controller`` on ``device`` along ``traj`` and return the :class:`Run`.

    Parameters
    ----------
    device : Equipment
        Anything implementing :class:`viscoarm.equipment.protocol.Equipment`.
    controller : object
        ``reset(q0)`` and ``step(k, q_meas) -> (volts (2,), parts dict)``.
    traj : Trajectory
        Reference on the controller grid (``traj.t[k] = k dt``).
    params : Params, optional
        For hand-path kinematics and metadata (default: ``controller.params`` if it has one).
    seed : int or None
        Passed to ``device.reset``.
    q0 : array_like (2,), optional
        Initial posture [rad] (default: the first reference sample).
    """
    params = params if params is not None else getattr(controller, "params", None)
    n = len(traj.t)
    dt = float(traj.t[1] - traj.t[0]) if n > 1 else 0.01
    q0 = np.asarray(traj.q[0] if q0 is None else q0, float)
    reading = device.reset(q0=q0, seed=seed)
    controller.reset(q0)
    cpr = device.counts_per_rev
    q = np.zeros((n, 2))
    q_true = np.full((n, 2), np.nan)
    qd_est = np.zeros((n, 2))
    volts = np.zeros((n, 2))
    tau = np.full((n, 2), np.nan)
    status = np.zeros(n, dtype=np.int64)
    counts = np.zeros((n, 2), dtype=np.int64)
    parts: dict[str, np.ndarray] = {}
    faults: list = []
    t_start = time.perf_counter()
    for k in range(n):
        if k > 0:
            reading = device.read()
        qk = counts_to_angle(reading.counts, cpr)
        q[k] = qk
        counts[k] = reading.counts
        status[k] = reading.status
        info = reading.info
        if "q_true" in info:
            q_true[k] = info["q_true"]
        if k > 0 and "tau" in info:      # torque held over the previous sample
            tau[k - 1] = info["tau"]
        u, p = controller.step(k, qk)
        u = np.asarray(u, float)
        device.write(u)
        volts[k] = u
        for name, val in p.items():
            if name in ("q_est", "qd_est"):
                continue
            if name not in parts:
                parts[name] = np.zeros((n, 2))
            parts[name][k] = val
        if "qd_est" in p:
            qd_est[k] = p["qd_est"]
        device.wait_until((k + 1) * dt)
    last = device.read()
    if "tau" in last.info:
        tau[n - 1] = last.info["tau"]
    wall = time.perf_counter() - t_start
    hand = forward_kinematics(q, params) if params is not None else np.full((n, 2), np.nan)
    hand_ref = (traj.hand if getattr(traj, "hand", None) is not None
                else forward_kinematics(traj.q, params))
    m = {"version": __version__, "seed": seed, "dt": dt, "n_steps": n,
         "trajectory": getattr(traj, "name", "trajectory"), "counts_per_rev": list(cpr),
         "wall_time_s": wall, "label": label or getattr(controller, "label", "run"),
         "device": type(device).__name__}
    if isinstance(getattr(device, "integrator", None), str):    # SimulatedArm: RK4 or ROS2
        m["integrator"] = device.integrator
    tmeta = getattr(traj, "meta", None) or {}
    if "t_move" in tmeta:
        m["t_move"] = list(tmeta["t_move"])
    if params is not None:
        m["params"] = params.to_dict()
    describe = getattr(controller, "describe", None)
    if callable(describe):
        m["controller"] = describe()
    if meta:
        m.update(meta)
    return Run(t=np.asarray(traj.t, float), ref=np.asarray(traj.q, float),
               ref_qd=np.asarray(traj.qd, float), q=q, q_true=q_true, qd_est=qd_est,
               volts=volts, parts=parts, tau=tau, hand=hand, hand_ref=hand_ref, status=status,
               faults=faults, meta=m, counts=counts)
