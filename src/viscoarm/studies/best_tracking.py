"""Beyond the paper: the best tracking the building blocks allow, against the encoder floor.

The search combines every building block of the controller:

- feedforward: none, the mechanical model, each learner of the generalisation study (gated);
- feedback: viscoelastic (eq. 51) or the diagonal PD baseline;
- operator structure (:mod:`viscoarm.control.operators`): none, ``coprime``, ``observer``,
  ``both``; its design parameter k and the cut-off of its differentiation filter F;
- the cut-off of the velocity estimator's RC filter.

Score of a configuration: the larger over the two links of RMSE / quantisation floor
(:func:`viscoarm.loop.metrics.quantisation_floor`: an ideal tracker seen through the encoders),
mean over the *search* seeds, on the study's target trajectory (the default reach). The search
is in three steps: (1) every feedforward x feedback x structure at the default k and
cut-offs; (2) for the :data:`TOP` best of (1), coordinate descent over the velocity cut-off,
F's cut-off and k on their grids (two passes); (3) the :data:`CONFIRM` best configurations of
(1) and (2) again on the twelve :data:`CONFIRM_SEEDS`, and the best mean score over all 15
search seeds wins (near the optimum the scores of the best configurations differ by 2-5 %,
less than the seed-to-seed spread of about 10 %, so a choice on three seeds alone would mostly
pick noise; over 15 seeds the standard error is about 3 %). The best configuration is then run on
fresh *test* seeds (never used in the search) on the target trajectory and, with the first test
seed, on every held-out case (:mod:`viscoarm.studies.heldout`).

Runs are on the rigid arm of the preset (:data:`N_MODES`; see
:mod:`viscoarm.studies.benchmark` for the measured difference to the one-mode arm) through the
fused loop, exactly as ``viscoarm run --modes 0`` runs them, so the command line the study
prints gives the reported RMSE (tested).
"""
from __future__ import annotations

import math

import numpy as np

from ..control.feedforward import MechanicalFeedforward, NoFeedforward
from ..loop.metrics import quantisation_floor
from .parallel import run_tasks

#: Assumed modes of link 2 in the search (the rigid arm; module docstring).
N_MODES = 0
#: Sensor-noise seeds of the search and of the report (disjoint: the reported numbers come from
#: seeds the search never saw).
SEARCH_SEEDS = (4000, 4001, 4002)
CONFIRM_SEEDS = tuple(range(4100, 4112))
TEST_SEEDS = (5000, 5001, 5002, 5003, 5004)
FEEDBACKS = ("viscoelastic", "pd")
STRUCTURES = ("none", "coprime", "observer", "both")
#: Grids of the coordinate descent (assumed: around the defaults 0.3, 10 Hz, 10 Hz; k below the
#: critical 0.68 of the default filter; cut-offs below the 50 Hz Nyquist frequency).
KS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
FC_VELOCITY = (3.0, 4.0, 5.0, 6.0, 7.0, 10.0, 15.0)
FC_DIFF = (5.0, 7.0, 10.0, 14.0, 20.0, 30.0, 40.0, None)
DEFAULTS = {"k": 0.3, "fc_velocity": 10.0, "fc_diff": 10.0}
TOP = 3
CONFIRM = 8
QUICK = {"KS": (0.2, 0.4), "FC_VELOCITY": (5.0, 10.0), "FC_DIFF": (10.0, 20.0), "TOP": 1,
         "passes": 1, "CONFIRM": 2}


def _ff(ff, params):
    if isinstance(ff, str):
        return MechanicalFeedforward(params) if ff == "mechanical" else NoFeedforward()
    return ff


def run_design(task) -> list:
    """RMSEs of several feedforwards under one controller design: ``task = (params, traj,
    design, [feedforward], seeds, R, D, runner)`` -> per feedforward a list of RMSE (2,) [rad]
    per seed (NaN for a run that blew up or faulted); ``runner`` None: the simulated arm."""
    from ..control.system import make_controller
    from ..loop.runner import closed_loop
    params, traj, design, ffs, seeds, R, D, runner = task
    k = None if design["structure"] == "none" else design["k"]
    base = make_controller(params, traj, feedforward="none", feedback=design["feedback"], k=k,
                           structure="coprime" if k is None else design["structure"],
                           fc_diff=design["fc_diff"], fc_velocity=design["fc_velocity"],
                           R=R, D=D)
    out = []
    for ff in ffs:
        ctrl = base.with_feedforward(_ff(ff, params))
        rm = []
        for s in seeds:
            run = closed_loop(runner, params, ctrl, traj, engine="fused", seed=s,
                              describe=False, on_blowup="record")
            rm.append(run.rmse() if not run.faults else np.full(2, np.nan))
        out.append(rm)
    return out


def _score(rmses, floor) -> float:
    r = np.asarray(rmses, float)
    if not np.all(np.isfinite(r)):
        return math.inf
    return float(np.mean(np.max(r / floor, axis=1)))


def _key(design: dict) -> tuple:
    return tuple(design[k] for k in ("feedforward", "feedback", "structure", "k",
                                     "fc_velocity", "fc_diff"))


def best_tracking(params, traj, feedforwards: dict, *, heldout_plans=None, quick: bool = False,
                  n_jobs=1, scheduler=None, progress=None, R=None, D=None,
                  runner=None) -> dict:
    """Search the best configuration (module docstring).

    Parameters
    ----------
    params : Params
        The preset (runs use ``arm.n_modes =`` :data:`N_MODES`).
    traj : Trajectory
        The target trajectory (the default reach).
    feedforwards : dict
        Name -> feedforward for ``traj`` (a member or a planned one); ``"none"`` and
        ``"mechanical"`` are added.
    heldout_plans : callable, optional
        ``heldout_plans(name)`` -> list of ``(Trajectory, feedforward)`` over the held-out
        cases for feedforward ``name``, for the evaluation of the best configuration there
        (called once, for the best).
    quick : bool
        Reduced grids (:data:`QUICK`).
    R, D : array_like (2, 2), optional
        Feedback gains [N m/rad], [N m s/rad] (None: the default gains).
    runner : DeviceRunner, optional
        Where the runs execute (None: the simulated rigid arm).

    Returns
    -------
    dict
        ``best`` (the configuration), ``rmse`` (first test seed) and ``rmse_test`` (per test
        seed) [rad], ``floor`` [rad], ``ratio_to_floor``, ``search`` (step-1 rows and the
        step-2 designs tried, with their scores), ``heldout`` (per case RMSE and ratio to the
        floor), ``seeds``, ``n_modes``, ``n_runs``.
    """
    p = params.replace(**{"arm.n_modes": N_MODES, "equipment.integrator": "rk4"})
    floor = quantisation_floor(p.equipment.encoder_counts)
    names = ["none", "mechanical"] + [n for n in feedforwards if n not in ("none", "mechanical")]
    ffs = {"none": "none", "mechanical": "mechanical", **feedforwards}
    grids = dict(KS=KS, FC_VELOCITY=FC_VELOCITY, FC_DIFF=FC_DIFF, TOP=TOP, passes=2,
                 CONFIRM=CONFIRM)
    if quick:
        grids.update(QUICK)
    n_runs = 0
    done = [0]

    def prog(_):
        done[0] += 1
        if progress:
            progress(done[0])

    # step 1: every feedforward x feedback x structure at the defaults
    designs = [{"feedback": fb, "structure": st, **DEFAULTS} for fb in FEEDBACKS
               for st in STRUCTURES]
    tasks = [(p, traj, d, [ffs[n] for n in names], SEARCH_SEEDS, R, D, runner)
             for d in designs]
    res = run_tasks(run_design, tasks, n_jobs=n_jobs, scheduler=scheduler, progress=prog)
    n_runs += len(designs) * len(names) * len(SEARCH_SEEDS)
    step1, scores = [], {}
    for d, per_ff in zip(designs, res):
        for n, rm in zip(names, per_ff):
            cfg = {"feedforward": n, **d}
            sc = _score(rm, floor)
            scores[_key(cfg)] = sc
            step1.append({**cfg, "rmse": np.nanmean(np.asarray(rm, float), axis=0).tolist(),
                          "score": sc})
    step1.sort(key=lambda r: r["score"])
    # step 2: coordinate descent around the best few
    tried = []
    for start in step1[:grids["TOP"]]:
        cfg = {k: start[k] for k in ("feedforward", "feedback", "structure", "k",
                                     "fc_velocity", "fc_diff")}
        best_sc = start["score"]
        for _ in range(grids["passes"]):
            for param, grid in (("fc_velocity", grids["FC_VELOCITY"]),
                                ("fc_diff", grids["FC_DIFF"]), ("k", grids["KS"])):
                if param == "k" and cfg["structure"] in ("none", "observer"):
                    continue                 # k not used
                if param == "fc_diff" and cfg["structure"] == "none":
                    continue
                cands = [{**cfg, param: v} for v in grid if _key({**cfg, param: v}) not in scores]
                if cands:
                    tasks = [(p, traj, c, [ffs[c["feedforward"]]], SEARCH_SEEDS, R, D, runner)
                             for c in cands]
                    out = run_tasks(run_design, tasks, n_jobs=n_jobs, scheduler=scheduler,
                                    progress=prog)
                    n_runs += len(cands) * len(SEARCH_SEEDS)
                    for c, rm in zip(cands, out):
                        scores[_key(c)] = _score(rm[0], floor)
                        tried.append({**c, "rmse": np.nanmean(np.asarray(rm[0], float),
                                                               axis=0).tolist(),
                                      "score": scores[_key(c)]})
                for v in grid:
                    sc = scores.get(_key({**cfg, param: v}), math.inf)
                    if sc < best_sc:
                        best_sc, cfg = sc, {**cfg, param: v}
    # step 3: the best few on more seeds
    pool = {}
    for r in sorted(step1 + tried, key=lambda r: r["score"]):
        cfg = {k: r[k] for k in ("feedforward", "feedback", "structure", "k", "fc_velocity",
                                 "fc_diff")}
        pool.setdefault(_key(cfg), (r["score"], cfg))
        if len(pool) == grids["CONFIRM"]:
            break
    cands = [cfg for _, cfg in pool.values()]
    tasks = [(p, traj, c, [ffs[c["feedforward"]]], CONFIRM_SEEDS, R, D, runner) for c in cands]
    out = run_tasks(run_design, tasks, n_jobs=n_jobs, scheduler=scheduler, progress=prog)
    n_runs += len(cands) * len(CONFIRM_SEEDS)
    n_s, n_c = len(SEARCH_SEEDS), len(CONFIRM_SEEDS)
    confirmed = []
    for (sc, c), rm in zip(pool.values(), out):
        total = (n_s * sc + n_c * _score(rm[0], floor)) / (n_s + n_c)
        confirmed.append({**c, "score_search": sc, "score": total})
    confirmed.sort(key=lambda r: r["score"])
    best = {k: confirmed[0][k] for k in ("feedforward", "feedback", "structure", "k",
                                         "fc_velocity", "fc_diff")}
    best_sc = confirmed[0]["score"]
    # the report: test seeds on the target, first test seed on the held-out cases
    rm_test = run_design((p, traj, best, [ffs[best["feedforward"]]], TEST_SEEDS, R, D,
                          runner))[0]
    n_runs += len(TEST_SEEDS)
    held = None
    if heldout_plans is not None:
        plans = heldout_plans(best["feedforward"])
        rows = []
        for t, ff in plans:
            rm = run_design((p, t, best, [ff], TEST_SEEDS[:1], R, D, runner))[0][0]
            rows.append({"trajectory": t.name, "rmse": np.asarray(rm).tolist(),
                         "ratio_to_floor": (np.asarray(rm) / floor).tolist()})
        n_runs += len(rows)
        ratios = np.array([r["ratio_to_floor"] for r in rows])
        held = {"rows": rows, "ratio_to_floor_mean": ratios.mean(axis=0).tolist(),
                "ratio_to_floor_max": ratios.max(axis=0).tolist(), "seed": TEST_SEEDS[0]}
    rm_test = np.asarray(rm_test, float)
    return {"best": best, "score_search": best_sc, "rmse": rm_test[0].tolist(),
            "rmse_test": rm_test.tolist(), "rmse_test_mean": rm_test.mean(axis=0).tolist(),
            "floor": floor.tolist(), "ratio_to_floor": (rm_test[0] / floor).tolist(),
            "search": {"step1": step1, "step2": tried, "step3": confirmed, "criterion":
                       "mean over the search seeds of max over links of RMSE / floor"},
            "heldout": held, "seeds": {"search": list(SEARCH_SEEDS),
                                       "confirm": list(CONFIRM_SEEDS), "test": list(TEST_SEEDS)},
            "command_seed": TEST_SEEDS[0], "n_modes": N_MODES, "n_runs": n_runs}


def command_line(best: dict, *, model_path=None, preset: str = "paper", trajectory=None,
                 seed: int = TEST_SEEDS[0]) -> str:
    """The ``viscoarm run`` command that runs configuration ``best`` (absolute paths as given;
    quote-safe for a POSIX shell)."""
    import shlex
    args = ["viscoarm", "run"]
    ff = best["feedforward"]
    if ff in ("none", "mechanical"):
        args += ["--feedforward", ff]
    else:
        args += ["--feedforward", "svr", "--model", str(model_path)]
    args += ["--feedback", best["feedback"]]
    if best["structure"] == "none":
        args += ["--k", "none"]
    else:
        args += ["--k", f"{best['k']:g}", "--structure", best["structure"],
                 "--fc-diff", "none" if best["fc_diff"] is None else f"{best['fc_diff']:g}"]
    args += ["--fc-velocity", f"{best['fc_velocity']:g}", "--modes", str(N_MODES),
             "--integrator", "rk4", "--seed", str(seed)]
    if preset != "paper":
        args += ["--preset", str(preset)]
    if trajectory is not None:
        args += ["--trajectory", str(trajectory)]
    return " ".join(shlex.quote(a) for a in args)
