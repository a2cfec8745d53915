"""Benchmark 9: EXP4's integration error over many closed-loop runs, not one.

Benchmark 1 gives EXP4's error on one run (the full controller's 6 s default reach). The error
of an integrator that controls its error per step is not one number: it depends on where the
joints stop and start, and its largest value over runs is what a user meets. This benchmark runs
the study's kinds of controller (feedforward none, mechanical and SVR at C = 0.1, trained on one
PD run of the default reach; operator k = 0.1 and 0.5) on the generalisation study's five
trajectories (the default reach with two noise seeds), in the fused loop with EXP4. Each run's
own held motor torques are then replayed:

- by RK4 at a quarter of the reference substep (:func:`~viscoarm.bench.reference.refined_replay`,
  the tight reference of benchmark 1);
- by EXP4 at the preset's ``exp_tolerance`` (:func:`~viscoarm.bench.reference.exp4_replay`: the
  same calls as the fused loop, so its angles are the run's own ``q_true``, checked here) and at
  the other tolerances asked for, each timed side by side with the others on the same torques.

Per tolerance: the largest and the median error per link over the runs [rad], how many runs
exceed the aims of issue 17 (1e-7 / 1e-6 rad, links 1 / 2), the step attempts, and the replay
time over the default tolerance's.
"""
from __future__ import annotations

import time

import numpy as np

from .closedloop import EXP4_AIMS, train_svr_feedforward
from .reference import exp4_replay, refined_replay

#: the extra tolerances compared with the preset's, as factors of it
TOLERANCE_FACTORS = (0.5,)


def _design(quick: bool) -> tuple[tuple, tuple]:
    """The feedforwards and operator k of the runs."""
    return (("none", "mechanical"), (0.5,)) if quick else (("none", "mechanical", "svr"),
                                                           (0.1, 0.5))


def _runs(params, trajs, quick: bool):
    """(name, controller, trajectory, seed) of the runs."""
    from ..control.system import make_controller
    from ..learning.feedforward import SVRFeedforwardController
    ff_svr = None if quick else train_svr_feedforward(params, trajs[0], C=0.1)
    kinds, ks = _design(quick)
    for ti, traj in enumerate(trajs):
        for kind in kinds:
            for k in ks:
                ff = SVRFeedforwardController(ff_svr.model) if kind == "svr" else kind
                cs = make_controller(params, traj, feedforward=ff, k=k)
                for seed in ((0, 1) if ti == 0 and not quick else (0,)):
                    yield f"{traj.name}/{kind}/k={k}/seed {seed}", cs, traj, seed


def bench_exp4_accuracy(quick: bool = False, *, trajs=None,
                        factors=TOLERANCE_FACTORS) -> dict:
    """EXP4's error over many runs against the tight reference (module docstring).

    Parameters
    ----------
    quick : bool
        Two runs (feedforward none and mechanical, k = 0.5) on the first trajectory only.
    trajs : list of Trajectory, optional
        Default: :func:`viscoarm.studies.generalisation.test_trajectories` (tests pass a short
        one).
    factors : tuple of float
        Other tolerances, as factors of the preset's ``exp_tolerance``.

    Returns
    -------
    dict
        ``runs`` (per run: ``name``, ``max_error_rad`` per tolerance label), ``design`` (the
        feedforwards, k and trajectory names), ``tolerances`` (per
        label: ``tol_rad_s``, ``max_error_rad`` and ``median_error_rad`` (2,) [rad],
        ``runs_over_aim``, ``attempts``, ``replay_s``, ``time_ratio`` to the default),
        ``replay_equals_run`` (the default replay's largest difference to the runs' own
        ``q_true`` [rad]: 0), ``aims``, ``n_runs``.
    """
    from ..loop.fused import fast_run
    from ..params import load_params
    from ..studies.generalisation import test_trajectories
    params = load_params("paper")
    if trajs is None:
        trajs = test_trajectories(params)
        if quick:
            trajs = trajs[:1]
    tol0 = float(params.equipment.exp_tolerance)
    tols = {"default": tol0, **{f"x{f:g}": tol0 * float(f) for f in factors}}
    aim = EXP4_AIMS["max_error_rad"]
    rows, same = [], 0.0
    work = {lab: 0 for lab in tols}
    wall = {lab: 0.0 for lab in tols}
    trajs = list(trajs)
    exp4_replay(params, trajs[0].q[0], np.zeros((2, 2)), 0.01, n_modes=1)   # load the kernel
    for i, (name, cs, traj, seed) in enumerate(_runs(params, trajs, quick)):
        run = fast_run(params, cs, traj, seed=seed, n_modes=1, integrator="exp4",
                       describe=False)
        dt = float(traj.t[1] - traj.t[0])
        ref = refined_replay(params, traj.q[0], run.tau, dt, n_modes=1, refine=4)
        errs = {}
        order = list(tols.items())
        for lab, tol in (order if i % 2 == 0 else order[::-1]):   # side by side, in turn
            t0 = time.perf_counter()
            q, attempts = exp4_replay(params, traj.q[0], run.tau, dt, n_modes=1, tol=tol)
            wall[lab] += time.perf_counter() - t0
            work[lab] += attempts
            errs[lab] = np.max(np.abs(q - ref), axis=0).tolist()
            if lab == "default":              # NaN where the run stopped: in both, or inf
                qt = np.asarray(run.q_true, float)
                d = np.abs(q - qt)
                same = max(same, float(np.inf if np.any(np.isnan(q) != np.isnan(qt)) else
                                       np.max(d, initial=0.0, where=~np.isnan(d))))
        rows.append({"name": name, "max_error_rad": {lab: errs[lab] for lab in tols}})
    kinds, ks = _design(quick)
    out = {"n_runs": len(rows), "runs": rows, "replay_equals_run": same,
           "design": {"feedforward": list(kinds), "k": list(ks),
                      "trajectories": [t.name for t in trajs]},
           "aims": {"max_error_rad": list(aim)},
           "reference": "RK4 at 1/4 of the reference substep", "tolerances": {}}
    for lab, tol in tols.items():
        E = np.array([r["max_error_rad"][lab] for r in rows])
        out["tolerances"][lab] = {"tol_rad_s": tol, **summarise(E, aim),
                                  "attempts": int(work[lab]), "replay_s": wall[lab],
                                  "time_ratio": wall[lab] / wall["default"]}
    return out


def summarise(E, aim) -> dict:
    """``max_error_rad``, ``median_error_rad`` (per link [rad]) and ``runs_over_aim`` of the
    runs' errors ``E`` (n, 2) [rad] against ``aim`` (2,): a run whose error is not finite (it
    stopped) counts as over the aim, and makes the largest error NaN."""
    E = np.asarray(E, float)
    over = ~np.all(np.isfinite(E), axis=1) | (E[:, 0] > aim[0]) | (E[:, 1] > aim[1])
    return {"max_error_rad": E.max(axis=0).tolist(),
            "median_error_rad": np.median(E, axis=0).tolist(), "runs_over_aim": int(over.sum())}


def format_bench(res: dict) -> str:
    """Plain-text block of :func:`bench_exp4_accuracy` for ``viscoarm bench``."""
    aim = res["aims"]["max_error_rad"]
    d = res["design"]
    L = [f"EXP4 over {res['n_runs']} closed-loop runs (feedforward {' / '.join(d['feedforward'])}, "
         f"k = {' / '.join(f'{k:g}' for k in d['k'])}; {', '.join(d['trajectories'])}), each "
         f"on its own held torques against {res['reference']}; max error per link [rad] (aim "
         f"{aim[0]:.0e} / {aim[1]:.0e}):",
         f"   {'exp_tolerance [rad/s]':<24}{'max link 1':>12}{'max link 2':>12}"
         f"{'median 1':>11}{'median 2':>11}{'over aim':>10}{'attempts':>10}{'time':>8}"]
    for lab, t in res["tolerances"].items():
        e, m = t["max_error_rad"], t["median_error_rad"]
        L.append(f"   {t['tol_rad_s']:<10.2g}{'(' + lab + ')':<14}{e[0]:>12.2e}{e[1]:>12.2e}"
                 f"{m[0]:>11.1e}{m[1]:>11.1e}{t['runs_over_aim']:>10d}{t['attempts']:>10d}"
                 f"{t['time_ratio']:>7.2f}x")
    L.append(f"   (the default replay equals the runs' own q_true to "
             f"{res['replay_equals_run']:.1e} rad; time: the replays' over the default's)")
    return "\n".join(L)
