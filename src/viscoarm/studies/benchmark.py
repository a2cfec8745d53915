"""The held-out benchmark run: every learner, with and without its gate, on every held-out case.

:func:`heldout_benchmark` takes fitted feedforward members (from
:func:`viscoarm.studies.generalisation.train_learners`), evaluates each learner once on all
held-out references (:func:`viscoarm.learning.planned.plan_many`) and runs the proposed
controller (viscoelastic feedback, operator loop ``"coprime"`` with ``k``) on every case with no
feedforward, the mechanical model and each learner gated and ungated, over
:data:`HELDOUT_SEEDS` sensor-noise seeds.

Runs are on the rigid arm of the study's preset (:data:`HELDOUT_N_MODES`): with the paper
preset's first mode at 591.6 Hz the one-mode arm changes these RMSEs by under 2 % (measured on
the default reach: 13.90 / 15.20 against 13.70 / 15.01 mrad without feedforward, 9.61 / 8.31
against 9.62 / 8.33 with the mechanical model) at a twentieth of the cost per run.

Scores per learner (:func:`summarise_heldout`): ``beats_mechanical`` is the fraction of cases
on which the learner's RMSE (mean over the seeds) is below the mechanical model's on both
links; ``worst_ratio_mechanical`` the largest ratio learner / mechanical over cases and links;
the same against no feedforward (``beats_none``, ``worst_ratio_none``).
"""
from __future__ import annotations

import numpy as np

from ..control.feedforward import MechanicalFeedforward, NoFeedforward
from ..control.system import DEFAULT_K
from ..learning.planned import plan_many
from .heldout import load_heldout
from .parallel import run_tasks

#: Assumed modes of link 2 in the held-out runs (module docstring: the rigid arm).
HELDOUT_N_MODES = 0
#: Sensor-noise seeds of every held-out run (assumed: two, apart from every training seed).
HELDOUT_SEEDS = (7000, 7001)


def _same(a, b) -> bool:
    return (a.correction is None) == (b.correction is None) and np.array_equal(
        a.base, b.base) and (a.correction is None or np.array_equal(a.correction, b.correction))


def _plan_task(task):
    """Worker: :func:`~viscoarm.learning.planned.plan_many` of one learner on every case."""
    member, trajs, name = task
    return plan_many(member, trajs, label=name)


def heldout_benchmark(params, members: dict, *, k=DEFAULT_K, quick: bool = False, n_jobs=1,
                      scheduler=None, progress=None, R=None, D=None,
                      seeds=HELDOUT_SEEDS, runner=None) -> dict:
    """Run the benchmark (module docstring).

    Parameters
    ----------
    params : Params
        The controller's parameters (the runs use them with ``arm.n_modes =``
        :data:`HELDOUT_N_MODES`).
    members : dict
        Name -> feedforward member (``SVRFeedforwardController`` or
        ``ResidualSVRFeedforward``); ``"none"`` and ``"mechanical"`` are added.
    k : float
        Operator design parameter of the proposed controller.
    quick : bool
        Every third case only.
    R, D : array_like (2, 2), optional
        Feedback gains [N m/rad], [N m s/rad] (None: the default gains).
    runner : DeviceRunner, optional
        Where the runs execute (None: the simulated rigid arm).

    Returns
    -------
    dict
        ``rows`` (one per learner, case and variant: ``learner``, ``variant`` ("gated",
        "raw" or "-" for the baselines), ``trajectory``, ``rmse`` (mean over seeds) [rad],
        ``gate_min`` per link), ``cases`` (names), ``families``, ``seeds``, ``n_modes``, ``k``,
        ``trajs``, ``params`` (those of the runs) and ``plans`` ``{(learner, variant, case):
        feedforward}`` (for :func:`example_runs`).
    """
    p = params.replace(**{"arm.n_modes": HELDOUT_N_MODES, "equipment.integrator": "rk4"})
    trajs = load_heldout(p, quick=quick)
    entries = [("none", "-", t, "none", None) for t in trajs]
    entries += [("mechanical", "-", t, "mechanical", None) for t in trajs]
    # each learner's plans on every case in a task of its own (the helpers: 1-1.5 s of this
    # process's time in the study, measured, while they idled); the same arrays as here
    planned = run_tasks(_plan_task, [(member, trajs, name) for name, member in members.items()],
                        n_jobs=n_jobs, scheduler=scheduler)
    for name, plans in zip(members, planned):
        for t, (raw, gated, gate) in zip(trajs, plans):
            gmin = gate.min(axis=0).tolist()
            entries.append((name, "gated", t, gated, gmin))
            if not _same(raw, gated):           # the same plan gives the same run: run once
                entries.append((name, "raw", t, raw, gmin))
    tasks = []
    for t in trajs:
        plans = [((name, variant), ff) for name, variant, tt, ff, _ in entries if tt is t]
        tasks.append((p, t, plans, k, tuple(seeds), R, D, runner))
    results = run_tasks(run_case, tasks, n_jobs=n_jobs, scheduler=scheduler, progress=progress)
    by = {}
    for t, res in zip(trajs, results):
        for (name, variant), rmses in res.items():
            by[(name, variant, t.name)] = rmses
    rows = []
    for name, variant, t, ff, gmin in entries:
        rows.append({"learner": name, "variant": variant, "trajectory": t.name,
                     "rmse": np.mean(by[(name, variant, t.name)], axis=0).tolist(),
                     "gate_min": gmin})
    for name, variant, t, ff, gmin in entries:         # an unchanged plan: the raw row is gated's
        if variant == "gated" and (name, "raw", t.name) not in by:
            rows.append({"learner": name, "variant": "raw", "trajectory": t.name,
                         "rmse": np.mean(by[(name, "gated", t.name)], axis=0).tolist(),
                         "gate_min": gmin})
    return {"rows": rows, "cases": [t.name for t in trajs],
            "families": {t.name: t.meta.get("family") for t in trajs}, "seeds": list(seeds),
            "n_modes": HELDOUT_N_MODES, "k": k, "trajs": trajs, "params": p,
            "plans": {(name, variant, t.name): ff for name, variant, t, ff, _ in entries},
            "runner": runner}


def run_case(task) -> dict:
    """RMSEs [rad] of one reference under several feedforwards: ``task = (params, traj,
    [(key, feedforward)], k, seeds, R, D, runner)`` -> ``{key: [rmse (2,) per seed]}``. One
    controller design for all of them (:meth:`ControlSystem.with_feedforward`), the fused loop
    (``runner`` None) or the device, a blown-up run recorded as NaN."""
    from ..control.system import make_controller
    from ..loop.runner import closed_loop
    params, traj, plans, k, seeds, R, D, runner = task
    base = make_controller(params, traj, feedforward="none", k=k, R=R, D=D)
    out = {}
    for key, ff in plans:
        ctrl = base.with_feedforward(MechanicalFeedforward(params) if ff == "mechanical"
                                     else NoFeedforward() if ff == "none" else ff)
        rm = []
        for s in seeds:
            run = closed_loop(runner, params, ctrl, traj, engine="fused", seed=s,
                              describe=False, on_blowup="record")
            rm.append(run.rmse() if not run.faults else np.full(2, np.nan))
        out[key] = rm
    return out


def example_runs(result: dict, example: dict, *, R=None, D=None) -> dict:
    """The runs (first seed) of a :func:`gate_example`: ``{"base", "raw", "gated": Run}``."""
    from ..control.system import make_controller
    from ..loop.runner import closed_loop
    t = next(tr for tr in result["trajs"] if tr.name == example["trajectory"])
    p = result["params"]
    base = make_controller(p, t, feedforward="none", k=result["k"], R=R, D=D)
    ff = {"base": MechanicalFeedforward(p) if example["base"] == "mechanical" else NoFeedforward(),
          "raw": result["plans"][(example["learner"], "raw", t.name)],
          "gated": result["plans"][(example["learner"], "gated", t.name)]}
    meta = {"feedback": base.feedback.describe(), "gains_source": base.meta.get("gains_source"),
            "k": result["k"], "heldout": True, "learner": example["learner"]}
    return {key: closed_loop(result.get("runner"), p, base.with_feedforward(f), t,
                             engine="fused", seed=result["seeds"][0], describe=False,
                             label=key, meta={**meta, "variant": key})
            for key, f in ff.items()}


def summarise_heldout(result: dict, learners, *, variant: str = "gated") -> list[dict]:
    """Per learner: ``beats_mechanical``, ``worst_ratio_mechanical``, ``mean_ratio_mechanical``
    (per link), ``beats_none``, ``worst_ratio_none``, ``worst_case`` (module docstring)."""
    rows = result["rows"]
    base = {b: {r["trajectory"]: np.asarray(r["rmse"]) for r in rows if r["learner"] == b}
            for b in ("none", "mechanical")}
    out = []
    for name in learners:
        mine = {r["trajectory"]: np.asarray(r["rmse"]) for r in rows
                if r["learner"] == name and r["variant"] == variant}
        if not mine:
            continue
        cases = list(mine)
        rec = {"learner": name, "variant": variant, "n_cases": len(cases)}
        for b in ("mechanical", "none"):
            ratio = np.array([mine[c] / base[b][c] for c in cases])
            worst = int(np.argmax(ratio.max(axis=1)))
            rec[f"beats_{b}"] = float(np.mean(np.all(ratio < 1.0, axis=1)))
            rec[f"worst_ratio_{b}"] = float(ratio.max())
            rec[f"worst_ratio_{b}_links"] = ratio.max(axis=0).tolist()
            rec[f"mean_ratio_{b}"] = ratio.mean(axis=0).tolist()
            rec[f"worst_case_{b}"] = cases[worst]
        out.append(rec)
    return out


def gate_example(result: dict, members: dict, prefer: str | None = None) -> dict | None:
    """The held-out case where a learner's raw correction hurt its base model most and the gated
    one does not (``None`` if there is none): the residual learners' base is the mechanical
    model, the voltage learners' no feedforward. A case of learner ``prefer`` wins if it has
    one, then one of a residual learner (the issue's case: a correction that makes its own base
    model worse), then the largest harm."""
    rows = result["rows"]
    rm = {(r["learner"], r["variant"], r["trajectory"]): np.asarray(r["rmse"]) for r in rows}
    best = None
    for name, member in members.items():
        base = "mechanical" if hasattr(member, "mech") else "none"
        order = 0 if name == prefer else 1 if base == "mechanical" else 2
        for c in result["cases"]:
            raw, gated = rm.get((name, "raw", c)), rm.get((name, "gated", c))
            b = rm[(base, "-", c)]
            if raw is None or gated is None or np.array_equal(raw, gated):
                continue
            hurt = (raw / b).max()
            if hurt > 1.0 and (gated / b).max() <= 1.0:
                score = (order, -hurt)
                if best is None or score < best[0]:
                    best = (score, {"learner": name, "trajectory": c, "base": base,
                                    "rmse_raw": raw.tolist(), "rmse_gated": gated.tolist(),
                                    "rmse_base": b.tolist()})
    return None if best is None else best[1]
