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

from ..equipment.protocol import counts_to_angle
from .recorder import Recorder, run_meta, runner_dt
from .run import Run


def run_closed_loop(device, controller, traj, *, params=None, seed: int | None = 0,
                    q0=None, label: str | None = None, meta: dict | None = None,
                    describe: bool = True) -> Run:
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
    label, meta : optional
        The run's label (default ``controller.label``) and extra metadata.
    describe : bool
        Record ``controller.describe()`` in ``meta["controller"]``.

    Examples
    --------
    >>> from viscoarm.control.system import make_controller
    >>> from viscoarm.equipment.simulated import SimulatedArm
    >>> from viscoarm.loop.reference import run_closed_loop
    >>> from viscoarm.params import load_params
    >>> from viscoarm.trajectories import default_trajectory
    >>> p = load_params("paper").replace(**{"arm.n_modes": 0})
    >>> traj = default_trajectory(p)
    >>> run = run_closed_loop(SimulatedArm(p, seed=0), make_controller(p, traj), traj)
    >>> run.meta["device"], run.volts.shape
    ('SimulatedArm', (601, 2))
    """
    params = params if params is not None else getattr(controller, "params", None)
    n = len(traj.t)
    dt = runner_dt(traj)
    q0 = np.asarray(traj.q[0] if q0 is None else q0, float)
    reading = device.reset(q0=q0, seed=seed)
    controller.reset(q0)
    cpr = device.counts_per_rev
    rec = Recorder(traj, keep_counts=True)
    t_start = time.perf_counter()
    for k in range(n):
        if k > 0:
            reading = device.read()
        qk = counts_to_angle(reading.counts, cpr)
        rec.reading(k, qk, reading)
        u, p = controller.step(k, qk)
        u = np.asarray(u, float)
        device.write(u)
        rec.step(k, u, p)
        device.wait_until((k + 1) * dt)
    rec.last_reading(device.read())
    m = run_meta(traj, params=params, controller=controller, seed=seed, dt=dt,
                 counts_per_rev=cpr, label=label, device=type(device).__name__,
                 describe=describe)
    m["wall_time_s"] = time.perf_counter() - t_start
    if isinstance(getattr(device, "integrator", None), str):    # SimulatedArm: RK4 or ROS2
        m["integrator"] = device.integrator
    if meta:
        m.update(meta)
    return rec.finish(params=params, meta=m)
