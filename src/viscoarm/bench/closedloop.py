"""Benchmarks 1 and 2: one closed-loop run, and MuJoCo against the compiled path.

1. :func:`bench_full_controller`: one 6 s run of the full controller (viscoelastic feedback, SVR
   feedforward trained here on PD data, operator design) on the ``paper`` preset with the flexible
   mode: the plain reference path, the fused loop with RK4 (the reference integrator), with the
   exponential integrator EXP4 and with ROS2 at 1 ms and 0.5 ms, and the rigid arm for
   comparison; wall time, real-time factor, agreement with the reference, integration error
   against a tight reference; EXP4's time and error against fused RK4's (aim: at most 0.1x the
   time at max errors 1e-7 / 1e-6 rad); and the time outside the compiled loop against the whole
   call (aim: at most 25 %), for repeated calls of one controller (its feedforward plan kept) and
   for the first call of a new one (the plan computed).
2. :func:`bench_mujoco`: the rigid arm under the same PD loop, stepped by MuJoCo (RK4, 1 ms, a
   Python loop of ``mj_step`` with the controller in plain Python floats) and by viscoarm's fused
   compiled loop; the ratio, and the error of both against a tight reference
   (:func:`~viscoarm.bench.reference.tight_reference`) on each run's own held torques.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..control.system import make_controller
from ..equipment.simulated import SimulatedArm
from ..loop.reference import run_closed_loop
from ..loop.fused import fast_run, pack_controller, pack_plant
from ..trajectories import default_trajectory
from ..params import load_params
from .reference import refined_replay, tight_reference
from .timing import interleaved


def train_svr_feedforward(params, traj, *, C: float = 0.1, seed: int = 0):
    """A small SVR feedforward trained on one PD run of ``traj`` (rigid arm, the paper's way of
    logging data): returns an ``SVRFeedforwardController``."""
    from ..studies.training import collect_training_data
    from ..learning.feedforward import SVRFeedforwardController
    from ..learning.svr import SVRFeedforward

    ds = collect_training_data(params, traj, seed=seed, n_modes=0)
    return SVRFeedforwardController(SVRFeedforward(C=C).fit(ds.X, ds.y))


def integration_errors(params, runs: dict, *, dt: float, q0) -> dict:
    """Integration error of each run of benchmark 1 on its own held torques [rad].

    Flexible runs: max |q_true - refined_replay(tau, refine=4)| per link (RK4 at a quarter of
    SimulatedArm's substep); rigid runs: against :func:`tight_reference` (DOP853, rtol 1e-10).
    ``reference_self_error_rad``: refine 4 against refine 8 on the first flexible run (how tight
    the flexible reference itself is).
    """
    out = {"variants": {}}
    self_err = None
    for name, r in runs.items():
        if not name.startswith("fastloop"):   # the reference path equals fastloop rk4 (max_dq)
            continue
        if "flexible" in name:
            ref = refined_replay(params, q0, r.tau, dt, n_modes=1, refine=4)
            if self_err is None:
                fine = refined_replay(params, q0, r.tau, dt, n_modes=1, refine=8)
                self_err = np.max(np.abs(ref - fine), axis=0).tolist()
            how = "RK4 at 1/4 of the reference substep"
        else:
            ref = tight_reference(params, q0, r.tau, dt)
            how = "solve_ivp DOP853 rtol 1e-10"
        out["variants"][name] = {"max_error_rad": np.max(np.abs(r.q_true - ref), axis=0).tolist(),
                                 "reference": how}
    out["reference_self_error_rad"] = self_err
    out["encoder_count_rad"] = (2.0 * np.pi / np.asarray(params.equipment.encoder_counts,
                                                          float)).tolist()
    return out


#: aims of benchmark 1: EXP4 against fused RK4, and the time outside the compiled loop
EXP4_AIMS = {"time_ratio": 0.1, "max_error_rad": (1e-7, 1e-6)}
OVERHEAD_AIM = 0.25


def overhead(call_s: float, loop_s: float) -> float:
    """Fraction of a call spent outside the compiled loop [-]."""
    return (call_s - loop_s) / call_s


def bench_full_controller(repeats: int = 5, *, traj=None, include_reference: bool = True,
                          k: float = 0.5, seeds: int = 0, accuracy: bool = True) -> dict:
    """Benchmark 1: one closed-loop run of the full controller on the paper preset.

    Parameters
    ----------
    repeats : int
        Interleaved repetitions (medians reported).
    traj : Trajectory, optional
        Default: the 6 s default reach.
    include_reference : bool
        Also time the plain reference path (about 0.4 s per run with the flexible mode).
    k : float
        Operator design parameter.
    seeds : int
        If > 0, also the RMSE statistics over that many noise seeds of the flexible arm with
        RK4, ROS2 and the rigid arm (the quantised loop makes single runs diverge at the count
        level, so integrators are compared on distributions).
    accuracy : bool
        Also the integration error of every variant against a tight reference on its own held
        torques (:func:`integration_errors`, about 2 s).

    Returns
    -------
    dict
        Per variant: ``median_s`` (whole call), ``kernel_s`` (compiled loop only, from
        ``Run.meta``), ``realtime_factor`` (simulated / wall time), ``max_dq_true_rad`` and
        ``rmse_rad`` against the RK4 reference run, ``overhead`` (time outside the compiled
        loop over the call, median over calls timed for it); plus ``duration_s``, ``n_support``, ``cold_call`` (the first call
        of a new controller: ``median_s``, ``kernel_s``, ``overhead``), ``exp4`` (time ratios
        to fused RK4: ``time_ratio_loop`` the median over the repetitions of the compiled
        loops' ratio in each, ``time_ratio_loop_spread`` its smallest and largest,
        ``time_ratio_call`` the whole calls' medians) and, with ``accuracy``, ``accuracy``
        (:func:`integration_errors`) and ``exp4["max_error_rad"]``.
    """
    params = load_params("paper")
    traj = default_trajectory(params) if traj is None else traj
    duration = float(traj.t[-1] - traj.t[0] + (traj.t[1] - traj.t[0]))
    ff = train_svr_feedforward(params, traj)
    cs = make_controller(params, traj, feedforward=ff, k=k)
    runs = {}

    def fast(name, **kw):
        def f():
            runs[name] = fast_run(params, cs, traj, seed=0, describe=False, **kw)
        return f

    fns = {"fastloop rk4 (flexible)": fast("fastloop rk4 (flexible)", n_modes=1,
                                           integrator="rk4"),
           "fastloop exp4 (flexible)": fast("fastloop exp4 (flexible)", n_modes=1,
                                            integrator="exp4"),
           "fastloop ros2 1 ms (flexible)": fast("fastloop ros2 1 ms (flexible)", n_modes=1,
                                                 integrator="ros2", implicit_step=1e-3),
           "fastloop ros2 0.5 ms (flexible)": fast("fastloop ros2 0.5 ms (flexible)", n_modes=1,
                                                   integrator="ros2", implicit_step=5e-4),
           "fastloop rk4 (rigid)": fast("fastloop rk4 (rigid)", n_modes=0, integrator="rk4")}
    if include_reference:
        def ref():
            runs["reference (runner + SimulatedArm, rk4, flexible)"] = run_closed_loop(
                SimulatedArm(params, n_modes=1, integrator="rk4"), cs, traj, seed=0)
        fns = {"reference (runner + SimulatedArm, rk4, flexible)": ref, **fns}
    for f in fns.values():      # warm-up: compile or load the numba caches
        f()
    timing = interleaved(fns, repeats)
    base = runs["fastloop rk4 (flexible)"]
    out = {"duration_s": duration, "repeats": int(repeats), "controller": cs.label,
           "n_support": ff.model.n_support_.tolist(), "variants": {}}
    for name, tm in timing.items():
        r = runs[name]
        out["variants"][name] = {
            "median_s": tm["median_s"], "min_s": tm["min_s"], "kernel_s": None,
            "realtime_factor": duration / tm["median_s"],
            "max_dq_true_rad": float(np.nanmax(np.abs(r.q_true - base.q_true))),
            "rmse_rad": r.rmse().tolist()}
    # the compiled loop alone (Run.meta["wall_time_s"]), median over repetitions, and the
    # share of a call outside it, from the same calls (median of the per-call shares). The
    # variants in turn within each repetition, as in ``interleaved``: timed one variant after
    # the other, a drift of the machine's speed between them moved EXP4's ratio to fused RK4
    # between 0.09x and 0.14x in runs of the same code (measured); interleaved, 0.13-0.14x
    loops = [nm for nm in fns if nm.startswith("fastloop")]
    ks = {nm: [] for nm in loops}
    shares = {nm: [] for nm in loops}
    for _ in range(max(1, int(repeats))):
        for name in loops:
            t0 = time.perf_counter()
            fns[name]()
            call = time.perf_counter() - t0
            ks[name].append(runs[name].meta["wall_time_s"])
            shares[name].append(overhead(call, ks[name][-1]))
    for name in loops:
        out["variants"][name]["kernel_s"] = float(np.median(ks[name]))
        out["variants"][name]["kernel_realtime_factor"] = duration / float(np.median(ks[name]))
        out["variants"][name]["overhead"] = float(np.median(shares[name]))
    # the first call of a new controller: its feedforward plan is computed in the call
    from ..learning.feedforward import SVRFeedforwardController
    cold = {"median_s": [], "kernel_s": [], "overhead": []}
    for _ in range(max(1, int(repeats))):
        fresh = make_controller(params, traj, feedforward=SVRFeedforwardController(ff.model), k=k)
        t0 = time.perf_counter()
        r = fast_run(params, fresh, traj, seed=0, describe=False, n_modes=1, integrator="exp4")
        cold["median_s"].append(time.perf_counter() - t0)
        cold["kernel_s"].append(r.meta["wall_time_s"])
        cold["overhead"].append(overhead(cold["median_s"][-1], cold["kernel_s"][-1]))
    cold = {key: float(np.median(val)) for key, val in cold.items()}
    out["cold_call"] = {"variant": "fastloop exp4 (flexible)", **cold}
    rk, ex = out["variants"]["fastloop rk4 (flexible)"], out["variants"]["fastloop exp4 (flexible)"]
    ex_k = np.array(ks["fastloop exp4 (flexible)"])
    rk_k = np.array(ks["fastloop rk4 (flexible)"])
    out["exp4"] = {"time_ratio_loop": float(np.median(ex_k / rk_k)),   # per repetition: side
                   "time_ratio_loop_spread": [float(np.min(ex_k / rk_k)),   # by side in time
                                              float(np.max(ex_k / rk_k))],
                   "time_ratio_call": ex["median_s"] / rk["median_s"],
                   "aims": {"time_ratio": EXP4_AIMS["time_ratio"],
                            "max_error_rad": list(EXP4_AIMS["max_error_rad"]),
                            "overhead": OVERHEAD_AIM}}
    if accuracy:
        out["accuracy"] = integration_errors(params, runs, dt=float(traj.t[1] - traj.t[0]),
                                             q0=traj.q[0])
        acc = out["accuracy"]["variants"]
        out["exp4"]["max_error_rad"] = acc["fastloop exp4 (flexible)"]["max_error_rad"]
        out["exp4"]["rk4_max_error_rad"] = acc["fastloop rk4 (flexible)"]["max_error_rad"]
    if seeds > 0:
        kinds = {"rk4 (flexible)": dict(n_modes=1, integrator="rk4"),
                 "exp4 (flexible)": dict(n_modes=1, integrator="exp4"),
                 "ros2 1 ms (flexible)": dict(n_modes=1, integrator="ros2"),
                 "ros2 0.5 ms (flexible)": dict(n_modes=1, integrator="ros2",
                                                implicit_step=5e-4),
                 "rk4 (rigid)": dict(n_modes=0, integrator="rk4")}
        rm = {name: np.array([fast_run(params, cs, traj, seed=s, describe=False, **kw).rmse()
                              for s in range(int(seeds))]) for name, kw in kinds.items()}
        base = rm["rk4 (flexible)"]
        out["seed_statistics"] = {
            "n_seeds": int(seeds),
            **{name: {"rmse_mean_rad": v.mean(0).tolist(),
                      "rmse_std_rad": (v.std(0, ddof=1) if len(v) > 1 else 0 * v[0]).tolist(),
                      "mean_diff_vs_rk4_rad": (v - base).mean(0).tolist(),
                      # standard error of that paired mean difference (seed by seed)
                      "diff_std_err_rad": ((v - base).std(0, ddof=1) / np.sqrt(len(v))
                                           if len(v) > 1 else 0 * v[0]).tolist()}
               for name, v in rm.items()}}
    return out


# ---------------------------------------------------------------------------------------- MuJoCo
def mujoco_pd_loop(params, controller, traj, *, seed: int = 0, timestep: float = 1e-3):
    """The PD closed loop in a plain Python loop around MuJoCo's ``mj_step`` (RK4).

    The controller (``ControlSystem`` with a diagonal feedback, no feedforward plan beyond its
    precomputed values, no operator) and the drive chain are written in Python floats with the
    same arithmetic as the fused loop; the encoder noise is the same stream. The smooth Coulomb
    friction is ``qfrc_applied`` held over each ``mj_step``; viscous friction is MuJoCo damping.

    Returns
    -------
    q_true, tau, q_meas : ndarray (n, 2)
        True angle at each tick [rad], motor torque held over the tick [N m], encoder angle [rad].
    """
    import mujoco

    from ..equipment.mujoco_backend import build_model

    model, data = build_model(params, integrator="RK4", timestep=timestep)
    plant = pack_plant(params, n_modes=0, integrator="rk4")
    cp = pack_controller(controller, traj, describe=False)
    if cp.ctl[14] != 0:
        raise ValueError("mujoco_pd_loop: the operator loop is not written out here")
    n = len(traj.t)
    dt = float(traj.t[1] - traj.t[0])
    noise = plant.noise(seed, n).tolist()
    ref_q, ref_qd, plan = traj.q.tolist(), traj.qd.tolist(), cp.plan.tolist()
    R00, R01, R10, R11, D00, D01, D10, D11, g0, g1, a_rc, dt_e, l0, l1 = cp.ctl[:14].tolist()
    e = plant.eqp.tolist()
    lsb, half = e[0], e[1]
    cpr0, cpr1 = e[19], e[20]
    F1, F2, vc = plant.fric[2], plant.fric[3], plant.fric[4]
    nsub = max(1, math.ceil(dt / timestep - 1e-9))
    model.opt.timestep = dt / nsub
    q0 = traj.q[0]
    data.qpos[:] = q0
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    qpos, qvel, qfrc = data.qpos, data.qvel, data.qfrc_applied
    step = mujoco.mj_step
    tanh, rint = math.tanh, round
    two_pi = 2.0 * math.pi
    qp0, qp1 = float(q0[0]), float(q0[1])
    y0 = y1 = 0.0
    q_true = np.empty((n, 2))
    q_meas = np.empty((n, 2))
    tau = np.empty((n, 2))

    def chain(v, j):
        vv = v if math.isfinite(v) else 0.0
        code = min(max(rint(vv / lsb), -half), half - 1.0)
        vb = e[3 + j] * code * lsb
        vd = (e[9 + j] * (vb - e[5 + j]) if vb >= e[5 + j]
              else e[11 + j] * (vb - e[7 + j]) if vb <= e[7 + j] else 0.0)
        i = min(max(e[13 + j] * vd, -e[15 + j]), e[15 + j])
        return e[17 + j] * i

    for k in range(n):
        x0, x1 = qpos[0], qpos[1]
        q_true[k] = (x0, x1)
        m0 = two_pi * rint(x0 * cpr0 / two_pi + noise[k][0]) / cpr0
        m1 = two_pi * rint(x1 * cpr1 / two_pi + noise[k][1]) / cpr1
        q_meas[k] = (m0, m1)
        y0 += a_rc * ((m0 - qp0) / dt_e - y0)
        y1 += a_rc * ((m1 - qp1) / dt_e - y1)
        qp0, qp1 = m0, m1
        e0, e1 = ref_q[k][0] - m0, ref_q[k][1] - m1
        d0, d1 = ref_qd[k][0] - y0, ref_qd[k][1] - y1
        v0 = min(max((e0 * R00 + e1 * R01 + d0 * D00 + d1 * D01) / g0 + plan[k][0], -l0), l0)
        v1 = min(max((e0 * R10 + e1 * R11 + d0 * D10 + d1 * D11) / g1 + plan[k][1], -l1), l1)
        t0, t1 = chain(v0, 0), chain(v1, 1)
        tau[k] = (t0, t1)
        for _ in range(nsub):
            qfrc[0] = t0 - F1 * tanh(qvel[0] / vc)
            qfrc[1] = t1 - F2 * tanh(qvel[1] / vc)
            step(model, data)
    return q_true, tau, q_meas


def bench_mujoco(repeats: int = 5, *, traj=None, reference: bool = True) -> dict:
    """Benchmark 2: the rigid PD loop stepped by MuJoCo vs viscoarm's compiled path.

    Returns
    -------
    dict
        ``mujoco_loop`` (Python loop of mj_step, controller in floats), ``mujoco_protocol``
        (``run_closed_loop(MujocoArm)``), ``mj_step_only`` (the bare stepping, no controller)
        and ``fastloop`` (fused compiled loop, whole call and kernel): median times [s];
        ``ratio_mujoco_loop_over_fastloop``; with ``reference``, ``max_error_rad`` of the
        mujoco loop and of the fastloop against :func:`tight_reference` on their own held
        torques, and the RMSE of each run.
    """
    import mujoco

    from ..equipment.mujoco_backend import MujocoArm, build_model

    params = load_params("paper")
    traj = default_trajectory(params) if traj is None else traj
    cs = make_controller(params, traj, feedback="pd")
    n = len(traj.t)
    dt = float(traj.t[1] - traj.t[0])
    res = {}
    model, data = build_model(params)
    nsteps = n * max(1, math.ceil(dt / 1e-3 - 1e-9))

    def steps_only():
        mujoco.mj_resetData(model, data)
        for _ in range(nsteps):
            mujoco.mj_step(model, data)

    def mj_loop():
        res["mujoco"] = mujoco_pd_loop(params, cs, traj, seed=0)

    def mj_protocol():
        res["protocol"] = run_closed_loop(MujocoArm(params), cs, traj, seed=0)

    def fl():
        res["fast"] = fast_run(params, cs, traj, seed=0, n_modes=0, integrator="rk4",
                               describe=False)

    fns = {"mujoco_loop": mj_loop, "fastloop": fl, "mujoco_protocol": mj_protocol,
           "mj_step_only": steps_only}
    for f in fns.values():
        f()
    timing = interleaved(fns, repeats)
    kern = []
    for _ in range(max(1, int(repeats))):
        fl()
        kern.append(res["fast"].meta["wall_time_s"])
    out = {"n_ticks": n, "mj_steps": nsteps, "repeats": int(repeats),
           "times_s": {k: v["median_s"] for k, v in timing.items()},
           "fastloop_kernel_s": float(np.median(kern))}
    out["ratio_mujoco_loop_over_fastloop"] = out["times_s"]["mujoco_loop"] / out["times_s"]["fastloop"]
    out["ratio_mujoco_loop_over_fastloop_kernel"] = (out["times_s"]["mujoco_loop"]
                                                     / out["fastloop_kernel_s"])
    q_mj, tau_mj, qm_mj = res["mujoco"]
    fast = res["fast"]
    out["rmse_rad"] = {"mujoco_loop": np.sqrt(np.mean((traj.q - qm_mj) ** 2, axis=0)).tolist(),
                       "fastloop": fast.rmse().tolist(),
                       "mujoco_protocol": res["protocol"].rmse().tolist()}
    if reference:
        q0 = traj.q[0]
        ref_mj = tight_reference(params, q0, tau_mj, dt)
        ref_fast = tight_reference(params, q0, fast.tau, dt)
        out["max_error_rad"] = {"mujoco_loop": float(np.max(np.abs(q_mj - ref_mj))),
                                "fastloop": float(np.max(np.abs(fast.q_true - ref_fast)))}
    return out
