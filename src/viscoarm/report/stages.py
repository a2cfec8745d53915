"""The stages of the reproduce study, each a cached, self-describing computation.

=====  =================  ===============================================  ==================
 no.   id                 what                                             paper
=====  =================  ===============================================  ==================
 1     viscoelasticity    human R, D and the robot's scaled values;        Figures 6, 7
                          hand stiffness ellipses along the path
 2     training           PD runs on the target, one dataset per seed      Figure 8
 3     c_sweep            SVR feedforward for each C, chosen C per link    Table 3, Figure 10
 4     feedforward        none / mechanical model / SVR                    Table 4, Figs 11-13
 5     hand_path          hand path, target and measured                   Figure 14
 6     operator           k sweep with Lipschitz estimate; ablation        section 4.3
 7a    generalisation     learners on unseen trajectories                  (beyond)
 7b    autotune           automatic C, epsilon, kernel width               (beyond)
 7c    refinement         retrain on closed-loop data, iterate             (beyond)
 7d    best_tracking      the best combination of the building blocks      (beyond)
                          against the encoder floor
 8     linear_analysis    margins, bandwidth, modes, critical k; LQR       (beyond)
                          beside PD and the viscoelastic feedback
 9     animation          Figure 13's runs as an animated GIF              Figure 13
=====  =================  ===============================================  ==================

A stage is a :class:`Stage`: its ``settings(cfg)`` (what decides its numbers; hashed into the
cache key together with the keys of the stages it ``needs``) and its ``compute(ctx)``, which
returns the stage's JSON data and writes its runs, datasets, models and figures through the
:class:`StageContext`. Runs go through :meth:`Run.save`, datasets through ``Dataset.save``,
models through :func:`viscoarm.learning.save_model`; a later stage reloads them from the
cache (:func:`load_runs`, :func:`load_datasets`).

Every closed-loop run of every stage uses the study's feedback gains (``cfg.gains()``: the
``--viscoelasticity`` entry scaled to the robot, or the default gains), and stages 1-6, 7b, 7c
use the study's target trajectory (``--trajectory`` or the default reach); both are in the
stages' settings (:meth:`StudyConfig.inputs`), 7a's without the trajectory file.
"""
from __future__ import annotations

import re
from functools import partial
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..fileio import atomic_write_bytes
from ..loop.run import Run
from .cache import CacheEntry
from .config import StudyConfig


class _Figures:
    """:mod:`viscoarm.report.figures`, imported (with matplotlib) on first use: the stage table
    is read on every call, also when every stage comes from the cache and nothing is drawn."""

    def __getattr__(self, name):
        from . import figures
        return getattr(figures, name)


F = _Figures()


# ------------------------------------------------------------------------------ context
def slug(text) -> str:
    """File-name-safe form of a run or dataset name (no dots: ``C0.1`` -> ``C0p1``, so that
    ``Run.save`` does not take a decimal part for a file suffix)."""
    s = re.sub(r"[^A-Za-z0-9+-]+", "_", str(text).replace(".", "p")).strip("_")
    return s or "run"


@dataclass
class StageContext:
    """What a stage's ``compute`` gets: the configuration, the trajectory, the upstream cache
    entries, its own (empty) cache folder, a progress callback and the study's runner (None:
    the simulated arm; :mod:`viscoarm.loop.runner`)."""

    cfg: StudyConfig
    traj: object
    folder: Path
    inputs: dict
    progress: Callable[[int], None] = lambda done: None
    runner: object = None
    runs: dict = field(default_factory=dict)
    figures: list = field(default_factory=list)
    datasets: dict = field(default_factory=dict)
    models: dict = field(default_factory=dict)
    #: ``submit(fn) -> Future`` running file writes (runs, figures) off this thread, in order,
    #: or None (written at once); :attr:`pending` holds the futures of this stage.
    writer: object = None
    pending: list = field(default_factory=list)
    #: A :class:`~viscoarm.report.drawing.FigureProcess` that draws the figures given as
    #: picklable functions (a ``functools.partial``), or None (drawn on the writer's thread).
    drawer: object = None

    def _write(self, fn) -> None:
        if self.writer is None:
            fn()
        else:
            self.pending.append(self.writer.submit(fn))

    @property
    def params(self):
        return self.cfg.params

    @property
    def n_jobs(self) -> int:
        return self.cfg.n_jobs

    @property
    def scheduler(self):
        return self.cfg.scheduler

    def save_run(self, name: str, run: Run, **info) -> str:
        """Save ``run`` as ``runs/<name>.csv`` + ``.json``; returns the stem."""
        stem = slug(name)
        if stem in self.runs:
            raise RuntimeError(f"duplicate run name {stem!r} in one stage")
        path = self.folder / "runs" / stem
        self._write(lambda: run.save(path))
        r = run.rmse()
        self.runs[stem] = {"file": f"runs/{stem}", "label": str(run.meta.get("label", name)),
                           "rmse": [float(x) if np.isfinite(x) else None for x in r],
                           "seed": run.meta.get("seed"), **info}
        return stem

    def save_dataset(self, name: str, ds, **info) -> str:
        stem = slug(name)
        (self.folder / "datasets").mkdir(parents=True, exist_ok=True)
        ds.save(self.folder / "datasets" / f"{stem}.csv")
        self.datasets[stem] = {"file": f"datasets/{stem}.csv", "n_samples": ds.n_samples, **info}
        return stem

    def save_model(self, name: str, model, meta: dict | None = None, **info) -> str:
        from ..learning import save_model
        stem = slug(name)
        (self.folder / "models").mkdir(parents=True, exist_ok=True)
        save_model(model, self.folder / "models" / f"{stem}.npz", meta=meta)
        self.models[stem] = {"file": f"models/{stem}.npz", **info}
        return stem

    def save_figure(self, fig_id: str, fig, *, paper_figure, title: str, caption: str) -> dict:
        """Write ``figures/<fig_id>.png`` and record it (``paper_figure`` None if ours).

        ``fig`` is a matplotlib Figure or a function of no argument that draws one; with a
        :attr:`writer`, the function runs on the writer's thread (the only thread that then
        draws; the main thread imported matplotlib before the first figure), after the writes
        submitted before it; with a :attr:`drawer` too, a function that pickles (a
        ``functools.partial`` of a module-level function and its data) is drawn in that
        process, and the writer's thread writes its bytes, in the same order."""
        rec = {"id": fig_id, "paper_figure": paper_figure, "title": title, "caption": caption,
               "file": f"figures/{fig_id}.png"}
        path = self.folder / rec["file"]
        if callable(fig):
            self._draw(fig, path, "output", lambda: F.save_png(fig(), path))
        else:
            F.save_png(fig, path)
        self.figures.append(rec)
        return rec

    def _draw(self, job, path, what: str, here) -> None:
        """Make the file ``path``: ``job`` (a function of no argument returning a Figure or
        bytes) in the :attr:`drawer`, its bytes written by the writer (``what`` names the
        output in an error), or, with no drawer or a job that cannot be pickled, ``here`` (a
        function of no argument that makes the file) run by :meth:`_write`."""
        ticket = None
        if self.drawer is not None and self.writer is not None:
            ticket = self.drawer.submit(job)     # None: cannot be pickled; drawn here then
        if ticket is None:
            self._write(here)
        else:
            self._write(lambda: atomic_write_bytes(path, self.drawer.output(ticket), what=what))

    def save_animation(self, fig_id: str, runs: dict, *, paper_figure, title: str, caption: str,
                       heading: str | None = None, **options) -> dict:
        """Write ``figures/<fig_id>.gif`` (:func:`viscoarm.loop.animation.animate_runs` of
        ``runs``, label -> Run, ``heading`` the animation's own title) and record it like a
        figure."""
        from ..loop.animation import animate_runs, animation_bytes
        rec = {"id": fig_id, "paper_figure": paper_figure, "title": title, "caption": caption,
               "file": f"figures/{fig_id}.gif"}
        (self.folder / "figures").mkdir(parents=True, exist_ok=True)
        path = self.folder / rec["file"]
        self._draw(partial(animation_bytes, runs, "gif", params=self.params, title=heading,
                           **options), path, "animation path",
                   lambda: animate_runs(runs, path, params=self.params, title=heading,
                                        **options))     # matplotlib: on the writer's thread
        self.figures.append(rec)
        return rec

    def sub_progress(self, offset: int) -> Callable[[int], None]:
        """A callback for a building block's ``progress(done)``, shifted by ``offset``."""
        return lambda done: self.progress(offset + int(done))


def load_runs(entry: CacheEntry, names=None) -> dict:
    """Runs of a cached stage (``Run.load`` of its CSV/JSON pairs), by stem."""
    recs = entry.data.get("runs", {})
    names = list(recs) if names is None else list(names)
    return {n: Run.load(entry.path(recs[n]["file"])) for n in names}


def load_datasets(entry: CacheEntry) -> list:
    """Datasets of a cached stage in the order recorded (``Dataset.load``)."""
    from ..learning import load_dataset
    return [load_dataset(entry.path(d["file"])) for d in entry.data["datasets"].values()]


def _f(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _flist(a):
    return [_f(x) for x in np.asarray(a, float).reshape(-1)]


# ------------------------------------------------------------------------------ stages
@dataclass(frozen=True)
class Stage:
    """One stage: id, display number and title, the stages it needs, its settings and its
    computation, and the number of progress units (None: unknown)."""

    id: str
    number: str
    title: str
    needs: tuple
    settings: Callable[[StudyConfig], dict]
    compute: Callable[[StageContext], dict]
    units: Callable[[StudyConfig], int | None]


def _base(cfg: StudyConfig) -> dict:
    """Settings every stage on the target trajectory shares: the parameters, the feedback
    gains (entry, SHA-256 of its file, scaled R, D) and the target trajectory file (path,
    SHA-256; None for the default reach)."""
    return {"params": cfg.params.to_dict(), **cfg.inputs()}


def _gains(ctx: "StageContext") -> dict:
    """``{"R": ..., "D": ...}`` keyword arguments for the building blocks (None: default)."""
    R, D = ctx.cfg.gains()
    return {"R": R, "D": D}


def _run_kw(ctx: "StageContext") -> dict:
    """The gains and the study's ``runner`` (None: the simulated arm; a device runner with
    ``reproduce --device``) for the studies that run closed loops."""
    return {**_gains(ctx), "runner": ctx.runner}


# 1 -------------------------------------------------------------------------------------
def _viscoelasticity(ctx: StageContext) -> dict:
    from ..human import (DEFAULT_ENTRY, ellipses_along_path, load_viscoelasticity,
                         scale_to_robot)

    human = ctx.cfg.human if ctx.cfg.human is not None else load_viscoelasticity(DEFAULT_ENTRY)
    sc = scale_to_robot(human, ctx.params)
    chosen = ctx.cfg.viscoelasticity is not None
    why = (f"chosen with --viscoelasticity {ctx.cfg.viscoelasticity}" if chosen else
           "our stand-in for the paper's Figure 6, whose numbers are not in the text")
    ell = ellipses_along_path(ctx.traj.t, ctx.traj.q, ctx.traj.hand, sc.R, sc.D, ctx.params)
    ctx.progress(1)
    ctx.save_figure("fig06_viscoelasticity", partial(F.fig6_viscoelasticity, human, sc),
                    paper_figure=6,
                    title="Multi-joint arm stiffness and viscosity",
                    caption=f"Figure 6: joint stiffness R [N m/rad] and viscosity D [N m s/rad] "
                            f"of the human arm ({human.name}, {human.citation}) and the values "
                            f"scaled to the robot at the start posture, used by the feedback "
                            f"controller (log scale); {why}.")
    ctx.save_figure("fig07_ellipses", partial(F.fig7_ellipses, ctx.traj.q, sc.R, ctx.params),
                    paper_figure=7,
                    title="Multi-joint viscoelasticity along the path",
                    caption="Figure 7: hand stiffness ellipses K = J^-T R J^-1 [N/m] of the "
                            "scaled stiffness at seven postures along the target hand path "
                            "(hand x, y in m); left: the arm at the start and the end of the "
                            "reach, right: the path enlarged.")
    ctx.progress(2)
    return {"entry": human.to_dict(), "scaled": sc.to_dict(), "ellipses": ell,
            "chosen": chosen, "source": ctx.cfg.viscoelasticity or DEFAULT_ENTRY,
            "sha256": ctx.cfg.viscoelasticity_sha256,
            "gains_used": {"R": sc.R.tolist(), "D": sc.D.tolist(),
                           "from": ("--viscoelasticity" if chosen
                                    else "viscoarm.human.default_gains")}}


# 2 -------------------------------------------------------------------------------------
def _training(ctx: StageContext) -> dict:
    from ..studies.training import collect_per_seed
    from ..learning.dataset import DEFAULT_FC

    rows = []
    first = None
    collected = collect_per_seed(ctx.params, ctx.traj, ctx.cfg.noise_seeds, n_jobs=ctx.n_jobs,
                                 scheduler=ctx.scheduler, **_run_kw(ctx))
    for i, (s, (ds, runs)) in enumerate(zip(ctx.cfg.noise_seeds, collected)):
        name = ctx.save_dataset(f"training_seed{s}", ds, seed=s)
        ctx.save_run(f"pd_training_seed{s}", runs[0], seed=s)
        first = ds if first is None else first
        rows.append({"seed": s, "dataset": name, "n_samples": ds.n_samples,
                     "volts_max_abs": _flist(np.max(np.abs(ds.volts), axis=0)),
                     "volts_rms": _flist(np.sqrt(np.mean(ds.volts**2, axis=0))),
                     "pd_rmse": _flist(runs[0].rmse())})
        ctx.progress(i + 1)
    s0 = ctx.cfg.noise_seeds[0]
    ctx.save_figure("fig08_training", partial(F.fig8_training, first, s0), paper_figure=8,
                    title="Training data of link 1 and link 2",
                    caption=f"Figure 8: training data logged under PD control on the target "
                            f"trajectory (noise seed {s0}): voltage applied to each motor "
                            f"driver [V], angle [rad] and angular velocity [rad/s] (link 2's "
                            f"through an RC filter at {DEFAULT_FC:g} Hz).")
    return {"rows": rows, "fc_link2_hz": DEFAULT_FC}


# 3 -------------------------------------------------------------------------------------
def _c_sweep_settings(cfg):
    from ..control.system import DEFAULT_K
    from ..learning.train import DEFAULT_EPSILON
    return {**_base(cfg), "Cs": list(cfg.Cs), "seeds": list(cfg.noise_seeds), "k": DEFAULT_K,
            "epsilon": DEFAULT_EPSILON, "gamma": "paper", "features": "paper"}


def _c_sweep(ctx: StageContext) -> dict:
    from ..studies.paper_tables import c_sweep
    from . import paper

    datasets = load_datasets(ctx.inputs["training"])
    res = c_sweep(ctx.params, ctx.traj, datasets, Cs=ctx.cfg.Cs, seeds=ctx.cfg.noise_seeds,
                  n_jobs=ctx.n_jobs, scheduler=ctx.scheduler, progress=ctx.progress,
                  **_run_kw(ctx))
    for C, run in res["runs"].items():
        ctx.save_run(f"svr_C{C:g}", run, C=float(C))
    rows = [{"C": float(r["C"]), "rmse": _flist(r["rmse"]), "rmse_std": _flist(r["rmse_std"]),
             "rmse_seeds": [_flist(x) for x in r["rmse_seeds"]]} for r in res["rows"]]
    chosen = [float(c) for c in res["chosen_C"]]
    ctx.save_figure("fig10_c_sweep", partial(F.fig10_c_sweep, res["runs"]), paper_figure=10,
                    title="The experimental results (C-sweep)",
                    caption="Figure 10: proposed control system with the SVR feedforward "
                            "trained at each C: angle of link 1 and link 2 [rad] against the "
                            "target, and tracking error [mrad] (first noise seed).")
    ctx.save_figure("fig10b_table3",
                    partial(F.fig_table3, rows, paper.TABLE3, paper.TABLE3_READ, chosen),
                    paper_figure=None, title="Table 3 as a plot",
                    caption="Table 3 as a plot: RMSE [mrad] against C, ours (mean and std over "
                            "the noise seeds) and the paper's; the dotted line is our choice of "
                            "C per link.")
    return {"rows": rows, "chosen_C": chosen, "seeds": list(ctx.cfg.noise_seeds),
            "test_seeds": [1000 + s for s in ctx.cfg.noise_seeds]}


# 4 -------------------------------------------------------------------------------------
def _feedforward_settings(cfg):
    from ..control.system import DEFAULT_K
    from ..learning.train import DEFAULT_EPSILON
    return {**_base(cfg), "seeds": list(cfg.noise_seeds), "k": DEFAULT_K,
            "epsilon": DEFAULT_EPSILON, "gamma": "paper", "features": "paper"}


def _feedforward(ctx: StageContext) -> dict:
    from ..learning.train import train_feedforward
    from ..studies.paper_tables import feedforward_comparison

    datasets = load_datasets(ctx.inputs["training"])
    C = ctx.inputs["c_sweep"].data["chosen_C"]
    res = feedforward_comparison(ctx.params, ctx.traj, datasets, C=tuple(C),
                                 seeds=ctx.cfg.noise_seeds, n_jobs=ctx.n_jobs,
                                 scheduler=ctx.scheduler, progress=ctx.progress,
                                 **_run_kw(ctx))
    for kind, run in res["runs"].items():
        ctx.save_run(f"ff_{kind}", run, feedforward=kind)
    ff = train_feedforward(datasets[0], C=tuple(C))
    ctx.save_model("svr_feedforward", ff.model,
                   meta={"C": C, "training_seed": ctx.cfg.noise_seeds[0], "stage": "feedforward"},
                   C=C, training_seed=ctx.cfg.noise_seeds[0])
    rows = [{"feedforward": r["feedforward"], "rmse": _flist(r["rmse"]),
             "rmse_std": _flist(r["rmse_std"]), "rmse_seeds": [_flist(x) for x in r["rmse_seeds"]]}
            for r in res["rows"]]
    runs = res["runs"]
    ctx.save_figure("fig11_none_vs_mechanical",
                    partial(F.fig11_13, runs, ("none", "mechanical"), 11,
                               "no feedforward vs mechanical-model feedforward"),
                    paper_figure=11, title="FF none vs mechanical model",
                    caption="Figure 11: comparison of no feedforward and the feedforward of the "
                            "mechanical (dynamic) model; angles [rad] and tracking errors [mrad].")
    ctx.save_figure("fig12_none_vs_svr",
                    partial(F.fig11_13, runs, ("none", "svr"), 12,
                                       "no feedforward vs SVR feedforward"),
                    paper_figure=12, title="FF none vs SVR",
                    caption=f"Figure 12: comparison of no feedforward and the SVR feedforward "
                            f"(C = {C[0]:g} / {C[1]:g} for link 1 / link 2); angles [rad] and "
                            f"tracking errors [mrad].")
    ctx.save_figure("fig13_all", partial(F.fig11_13, runs, ("none", "mechanical", "svr"), 13,
                                            "comparison of all control results"),
                    paper_figure=13, title="All control results",
                    caption="Figure 13: no feedforward, mechanical-model feedforward and SVR "
                            "feedforward with the same feedback and operator loop.")
    return {"rows": rows, "C": C, "seeds": list(ctx.cfg.noise_seeds)}


# 5 -------------------------------------------------------------------------------------
def _hand_path(ctx: StageContext) -> dict:
    from ..loop.metrics import hand_errors
    runs = load_runs(ctx.inputs["feedforward"], ["ff_none", "ff_mechanical", "ff_svr"])
    runs = {k[3:]: r for k, r in runs.items()}
    rows = [{"feedforward": kind, **{k: _f(v) for k, v in hand_errors(r).items()}}
            for kind, r in runs.items()]
    ctx.progress(1)
    ctx.save_figure("fig14_hand_path", partial(F.fig14_hand, runs), paper_figure=14,
                    title="Multi-joint arm movement trajectory",
                    caption="Figure 14: hand position [m], target and measured (encoder angles "
                            "through the forward kinematics) with the proposed control system "
                            "(SVR feedforward, bold) and the two other feedforwards; right: hand "
                            "position error [mm] against time [s].")
    return {"rows": rows}


# 6 -------------------------------------------------------------------------------------
def _operator_settings(cfg):
    from ..control.system import DEFAULT_K
    return {**_base(cfg), "ks": list(cfg.ks), "mismatches": list(cfg.mismatches),
            "seed": cfg.noise_seeds[0], "k": DEFAULT_K, "k_sweep_feedforward": "mechanical",
            "ablation_feedforwards": ["none", "mechanical"], "lipschitz_plant": "rigid"}


def _operator_units(cfg):
    from ..control.system import DEFAULT_K
    nk, nm = len(cfg.ks), len(cfg.mismatches)
    # the ablation's mechanical-feedforward runs the k sweep made already are not repeated
    reused = sum(1 for k in (0.0, DEFAULT_K) if k in cfg.ks) * nm
    return nk * nm + sum(1 for k in cfg.ks if k > 0) * nm + 4 * nm - reused


def _operator(ctx: StageContext) -> dict:
    from ..studies.operator import UNSTABLE_RMSE, ablation, k_sweep, known_from_sweep
    from ..control.system import DEFAULT_K

    cfg, s0 = ctx.cfg, ctx.cfg.noise_seeds[0]
    ks = k_sweep(ctx.params, ctx.traj, ks=cfg.ks, mismatches=cfg.mismatches,
                 feedforward="mechanical", seed=s0, n_jobs=ctx.n_jobs, scheduler=ctx.scheduler,
                 progress=ctx.progress, **_run_kw(ctx))
    done = len(ks["rows"]) + sum(1 for r in ks["rows"] if r["k"] > 0)
    k_crit = ks["k_crit"]
    rows = [{"k": float(r["k"]), "mismatch": float(r["mismatch"]), "rmse": _flist(r["rmse"]),
             "saturated_fraction": float(r["saturated_fraction"]), "stable": bool(r["stable"]),
             "lipschitz": _f(r["lipschitz"]) if "lipschitz" in r else None,
             "robust": r.get("robust")} for r in ks["rows"]]
    for (k, m), run in ks["runs"].items():
        ctx.save_run(f"k{k:g}_x{m:g}", run, k=float(k), mismatch=float(m))
    ab = ablation(ctx.params, ctx.traj, k=DEFAULT_K, mismatches=cfg.mismatches,
                  feedforwards=("none", "mechanical"), seeds=(s0,), n_jobs=ctx.n_jobs,
                  scheduler=ctx.scheduler, progress=ctx.sub_progress(done),
                  known_rmse=known_from_sweep(ks, "mechanical", s0), **_run_kw(ctx))
    ab_rows = [{"feedforward": r["feedforward"], "mismatch": float(r["mismatch"]),
                "k": float(r["k"]), "rmse_without": _flist(r["rmse_without"]),
                "rmse_with": _flist(r["rmse_with"]), "improvement": _flist(r["improvement"])}
               for r in ab["rows"]]
    ctx.save_figure("fig_operator_k_sweep", partial(F.fig_k_sweep, rows, k_crit),
                    paper_figure=None,
                    title="Operator design: k sweep",
                    caption=f"Operator design (paper section 4.3, eq. 58-59), mechanical-model "
                            f"feedforward: tracking RMSE [mrad] against the design parameter k "
                            f"for the nominal arm and with all inertias scaled (model mismatch); "
                            f"x = unstable (RMSE > {UNSTABLE_RMSE:g} rad or commands at the DA "
                            f"limit). Right: the numerical Lipschitz estimate of "
                            f"||[A(N + dN) - A N] M^-1|| (robust stability if < 1) and the "
                            f"critical k of the discrete Bezout loop.")
    ctx.save_figure("fig_operator_ablation", partial(F.fig_ablation, ab_rows), paper_figure=None,
                    title="Operator design: ablation",
                    caption=f"The same controller with and without the operator loop "
                            f"(k = {DEFAULT_K:g}), nominal arm and with inertia mismatch: RMSE "
                            f"[mrad] per link.")
    return {"k_sweep": {"rows": rows, "k_crit": _f(k_crit) if k_crit is not None else None,
                        "feedforward": "mechanical", "seed": s0},
            "ablation": {"rows": ab_rows, "seed": s0}}


# 7 -------------------------------------------------------------------------------------
def _beyond_params(cfg):
    """The arm of the beyond-the-paper studies (``cfg.beyond_n_modes``, see the config module)."""
    return cfg.params.replace(**{"arm.n_modes": cfg.beyond_n_modes})


def _beyond_settings(cfg):
    """Settings of 7b and 7c (on the target trajectory, with the study's gains)."""
    from ..control.system import DEFAULT_K
    return {"params": _beyond_params(cfg).to_dict(), "seed": cfg.beyond_seeds[0],
            "quick": cfg.beyond_quick, "k": DEFAULT_K, **cfg.inputs()}


def _generalisation_settings(cfg):
    """7a keeps its own trajectories: the gains only, not the target trajectory file; the
    held-out benchmark's files by content."""
    from ..studies.heldout import heldout_digest
    s = _beyond_settings(cfg)
    s.pop("trajectory_file")
    s["heldout_sha256"] = heldout_digest()
    return s


def _generalisation_units(cfg):
    from ..studies.generalisation import LEARNERS, test_trajectories
    from ..studies.heldout import heldout_index
    n_cases = len(heldout_index()["cases"][::3] if cfg.beyond_quick else heldout_index()["cases"])
    return (len(test_trajectories(_beyond_params(cfg), quick=cfg.beyond_quick))
            * (2 + len(LEARNERS)) + n_cases)


def _generalisation(ctx: StageContext) -> dict:
    from ..studies.generalisation import generalisation, summarise_generalisation
    p = _beyond_params(ctx.cfg)
    res = generalisation(p, seed=ctx.cfg.beyond_seeds[0], quick=ctx.cfg.beyond_quick,
                n_jobs=ctx.n_jobs, scheduler=ctx.scheduler, progress=ctx.progress, **_run_kw(ctx))
    rows = [{"learner": str(r["learner"]), "features": str(r.get("features", "")),
             "training": str(r.get("training", "")), "gamma": str(r.get("gamma", "")),
             "trajectory": str(r["trajectory"]), "seen": bool(r["seen"]),
             "rmse": _flist(r["rmse"])} for r in res["rows"]]
    for key, run in res.get("runs", {}).items():
        name = "__".join(map(str, key)) if isinstance(key, tuple) else str(key)
        ctx.save_run(f"gen_{name}", run)
    summary = [{"learner": s["learner"], "rmse_unseen_mean": _flist(s["rmse_unseen_mean"]),
                "beats_none_on_all_unseen": bool(s["beats_none_on_all_unseen"])}
               for s in summarise_generalisation(res)]
    tests = [str(t) for t in res.get("test_trajectories", [])]
    ctx.save_figure("fig_generalisation", partial(F.fig_generalisation, rows, tests),
                    paper_figure=None,
                    title="Generalisation to unseen trajectories",
                    caption="Beyond the paper: RMSE [mrad] of each feedforward (rows) on each "
                            "test trajectory (columns); * marks the one trajectory a learner was "
                            "trained on. 'target' learners are trained on the default reach (the "
                            "paper's way), 'excitation' learners on reaches in other directions.")
    out = {"rows": rows, "summary": summary,
           "train_trajectories": [str(t) for t in res.get("train_trajectories", [])],
           "target_trajectory": str(res.get("target_trajectory", ctx.traj.name)),
           "test_trajectories": tests, "n_modes": ctx.cfg.beyond_n_modes}
    _save_learners(ctx, res["members"])
    if res.get("heldout") is not None:
        out["heldout"] = _heldout(ctx, res["heldout"], res["members"])
    return out


def _save_learners(ctx: StageContext, members: dict) -> None:
    """Every learner as a model file (``models/gen_<learner>.npz``), for ``viscoarm run``."""
    from ..studies.excitation import excitation_design
    from ..studies.generalisation import LEARNERS
    info = {name: (feats, training, gamma, resid) for name, feats, training, gamma, resid
            in LEARNERS}
    for name, member in members.items():
        feats, training, gamma, resid = info[name]
        meta = {"target": "residual" if resid else "voltage", "learner": name,
                "features": feats, "data": training, "gamma": gamma, "stage": "generalisation",
                "preset": ctx.params.name, "seed": ctx.cfg.beyond_seeds[0]}
        if training == "excitation":
            meta["excitation"] = excitation_design()
        ctx.save_model(f"gen_{name}", member.model, meta=meta, learner=name,
                       target=meta["target"])


def _heldout(ctx: StageContext, h: dict, members: dict) -> dict:
    """The held-out benchmark's tables, its figure and the figure of the gate at work."""
    from ..learning.planned import plan_many
    from ..studies.benchmark import example_runs, gate_example, summarise_heldout
    from ..studies.generalisation import DEFAULT_LEARNER
    from . import figures_tracking as FT
    names = list(members)
    summary = summarise_heldout(h, names)
    summary_raw = summarise_heldout(h, names, variant="raw")
    ctx.save_figure("fig_heldout", partial(FT.fig_heldout, summary, summary_raw),
                    paper_figure=None,
                    title="Held-out benchmark",
                    caption=f"Beyond the paper: each learner on the {len(h['cases'])} held-out "
                            f"reaches and paths (viscoarm.studies.heldout; never used for "
                            f"training or tuning), proposed controller (k = {h['k']:g}), rigid "
                            f"arm, mean over noise seeds {h['seeds']}. Left: share of cases "
                            f"with a smaller RMSE than the mechanical model on both links; "
                            f"right: the worst RMSE ratio to the mechanical model over cases "
                            f"and links; with the out-of-distribution gate (blue) and without "
                            f"(red).")
    ex = gate_example(h, members, prefer=DEFAULT_LEARNER)
    if ex is not None:
        runs = example_runs(h, ex, **_gains(ctx))
        t = next(tr for tr in h["trajs"] if tr.name == ex["trajectory"])
        gate = plan_many(members[ex["learner"]], [t])[0][2]
        for key, run in runs.items():
            ctx.save_run(f"heldout_gate_{key}", run, role=key, learner=ex["learner"],
                         trajectory=ex["trajectory"])
        base = "the mechanical model" if ex["base"] == "mechanical" else "no feedforward"
        ctx.save_figure("fig_gate_example", partial(FT.fig_gate_example, runs, gate, ex),
                        paper_figure=None, title="The out-of-distribution gate at work",
                        caption=f"Beyond the paper: {ex['learner']} on the held-out case "
                                f"{ex['trajectory']} (noise seed {h['seeds'][0]}): without its "
                                f"gate the learned correction makes tracking worse than its "
                                f"base model ({base}); the gate (bottom, per link, 1 = full "
                                f"correction) sees the reference leave its training data and "
                                f"falls back to the base. Tracking errors [mrad] against time "
                                f"[s].")
    return {"cases": list(h["cases"]), "families": dict(h["families"]),
            "seeds": list(h["seeds"]), "n_modes": int(h["n_modes"]), "k": float(h["k"]),
            "rows": [{"learner": r["learner"], "variant": r["variant"],
                      "trajectory": r["trajectory"], "rmse": _flist(r["rmse"]),
                      "gate_min": None if r["gate_min"] is None else _flist(r["gate_min"])}
                     for r in h["rows"]],
            "summary": summary, "summary_raw": summary_raw, "default_learner": DEFAULT_LEARNER,
            "gate_example": ex}


def _autotune_settings(cfg):
    return {**_beyond_settings(cfg), "seeds": list(cfg.beyond_seeds)}


def _autotune(ctx: StageContext) -> dict:
    from ..studies.autotune import autotune
    p = _beyond_params(ctx.cfg)
    seeds = ctx.cfg.beyond_seeds
    if ctx.cfg.beyond_n_modes == ctx.cfg.n_modes:
        datasets = load_datasets(ctx.inputs["training"])[:len(seeds)]
    else:                                     # train on data of the arm it is tested on
        from ..studies.training import collect_training_data
        datasets = [collect_training_data(p, ctx.traj, seed=s, **_run_kw(ctx)) for s in seeds]
    res = autotune(p, ctx.traj, datasets, sweep_C=tuple(ctx.inputs["c_sweep"].data["chosen_C"]),
                seeds=seeds, quick=ctx.cfg.beyond_quick, n_jobs=ctx.n_jobs,
                scheduler=ctx.scheduler, progress=ctx.progress, **_run_kw(ctx))
    rows = [{"method": str(r["method"]), "C": _flist(r["C"]),
             "epsilon": _flist(r.get("epsilon", [np.nan, np.nan])),
             "gamma": [str(g) for g in np.atleast_1d(r.get("gamma", ["paper", "paper"]))],
             "rmse_test": _flist(r["rmse_test"]), "cost_s": float(r["cost_s"])}
            for r in res["rows"]]
    ctx.save_figure("fig_autotune", partial(F.fig_autotune, rows), paper_figure=None,
                    title="Automatic hyperparameter choice",
                    caption="Beyond the paper: test RMSE [mrad] (fresh noise seeds) of the SVR "
                            "feedforward with hyperparameters chosen by the C-sweep (the "
                            "paper's way), by cross-validated tracking error and by a "
                            "cross-validated regression proxy; right: wall time of each choice "
                            "[s] (timings vary from machine to machine).")
    return {"rows": rows, "grid": res.get("grid", []), "seeds": list(seeds),
            "n_modes": ctx.cfg.beyond_n_modes}


def _refinement_settings(cfg):
    return {**_beyond_settings(cfg), "iterations": cfg.refinement_iterations}


def _refinement(ctx: StageContext) -> dict:
    from ..control.system import DEFAULT_K
    from ..studies.refinement import refinement_arms
    p = _beyond_params(ctx.cfg)
    C = tuple(ctx.inputs["c_sweep"].data["chosen_C"])
    dataset = None
    if ctx.cfg.beyond_n_modes == ctx.cfg.n_modes:     # the training stage logged it already
        dataset = load_datasets(ctx.inputs["training"])[0]
    # the second arm, the same retraining without the operator loop: the loop's 1/(1 - k)
    # gain acts on the learned part of the logged voltage, and this arm shows the learning
    # without it
    res, plain = refinement_arms(p, ctx.traj, [{}, {"k": None}], n_jobs=ctx.n_jobs,
                                 scheduler=ctx.scheduler,
                                 iterations=ctx.cfg.refinement_iterations,
                                 seed=ctx.cfg.beyond_seeds[0], C=C, dataset=dataset,
                                 **_run_kw(ctx))
    rows = [{"iteration": int(r["iteration"]), "rmse": _flist(r["rmse"])} for r in res["rows"]]
    for it, run in res.get("runs", {}).items():
        ctx.save_run(f"refinement_iteration{it}", run, iteration=int(it))
    ctx.progress(2 * len(rows))
    rows_plain = [{"iteration": int(r["iteration"]), "rmse": _flist(r["rmse"])}
                  for r in plain["rows"]]
    ctx.save_figure("fig_refinement", partial(F.fig_refinement, rows, rows_plain, k=DEFAULT_K),
                    paper_figure=None, title="Iterative refinement",
                    caption="Beyond the paper: RMSE [mrad] per iteration; iteration 0 is trained "
                            "on PD data (the paper), iteration i on the data logged in the "
                            "closed-loop run of iteration i - 1 with the learned feedforward on; "
                            "solid: the proposed controller (operator loop, k = "
                            f"{DEFAULT_K:g}), dashed: the same without the operator loop.")
    return {"rows": rows, "rows_no_operator": rows_plain, "k": DEFAULT_K, "C": list(C),
            "n_modes": ctx.cfg.beyond_n_modes}


# 7d ------------------------------------------------------------------------------------
def _best_tracking_settings(cfg):
    from ..studies import best_tracking as B
    return {**_beyond_settings(cfg), "seeds": {"search": list(B.SEARCH_SEEDS),
                                               "confirm": list(B.CONFIRM_SEEDS),
                                               "test": list(B.TEST_SEEDS)},
            "n_modes": B.N_MODES}


def _best_tracking_units(cfg):
    return None


def _best_tracking(ctx: StageContext) -> dict:
    from ..learning.modelfile import load_model
    from ..learning.planned import plan_many
    from ..studies.best_tracking import N_MODES, best_tracking
    from ..studies.heldout import load_heldout
    from . import figures_tracking as FT
    p = _beyond_params(ctx.cfg)
    gen = ctx.inputs["generalisation"]
    members, stems = {}, {}
    for stem, rec in gen.data.get("models", {}).items():   # as viscoarm run --model loads them
        model = load_model(gen.path(rec["file"]))
        members[rec["learner"]] = _member(p, model)
        stems[rec["learner"]] = stem
    held = load_heldout(p.replace(**{"arm.n_modes": N_MODES}), quick=ctx.cfg.beyond_quick)
    ffs = {name: plan_many(m, [ctx.traj], label=name)[0][1] for name, m in members.items()}

    def held_plans(name):
        if name in ("none", "mechanical"):
            return [(t, name) for t in held]
        return [(t, pl[1]) for t, pl in zip(held, plan_many(members[name], held, label=name))]

    res = best_tracking(p, ctx.traj, ffs, heldout_plans=held_plans, quick=ctx.cfg.beyond_quick,
                        n_jobs=ctx.n_jobs, scheduler=ctx.scheduler, progress=ctx.progress,
                        **_run_kw(ctx))
    best = res["best"]
    run = _best_run(p, ctx, res, ffs)
    ctx.save_run("best_tracking", run, **{k: v for k, v in best.items() if k != "feedforward"},
                 feedforward=best["feedforward"])
    ctx.save_figure("fig_best_tracking",
                    partial(FT.fig_best_tracking, run, res["floor"], res["search"]["step1"]),
                    paper_figure=None, title="Best tracking against the encoder floor",
                    caption=f"Beyond the paper: the best combination of the building blocks "
                            f"found by the search (viscoarm.studies.best_tracking) on the "
                            f"target trajectory, test seed {res['command_seed']}: tracking error "
                            f"[mrad] against time [s] with the encoder quantisation floor "
                            f"(LSB / sqrt 12) shaded; right: the best score (max over links of "
                            f"RMSE / floor, search seeds) of each feedforward in the search's "
                            f"first step.")
    return {**{k: v for k, v in res.items() if k != "search"},
            "search": {"criterion": res["search"]["criterion"],
                       "step1": res["search"]["step1"], "step2": res["search"]["step2"],
                       "step3": res["search"]["step3"]},
            "model_stem": stems.get(best["feedforward"]), "trajectory": ctx.traj.name}


def _member(params, model):
    """The feedforward member of a loaded model file, as ``viscoarm run --model`` builds it."""
    from ..learning.feedforward import SVRFeedforwardController
    from ..learning.residual import ResidualSVRFeedforward
    if (getattr(model, "meta_", {}) or {}).get("target") == "residual":
        return ResidualSVRFeedforward(params, model)
    return SVRFeedforwardController(model)


def _best_run(p, ctx, res, ffs):
    """The run of the best configuration with the command's seed (for the figure and files)."""
    from ..control.system import make_controller
    from ..loop.runner import closed_loop
    from ..studies.best_tracking import N_MODES
    best = res["best"]
    pr = p.replace(**{"arm.n_modes": N_MODES, "equipment.integrator": "rk4"})
    ff = ffs.get(best["feedforward"], best["feedforward"])
    k = None if best["structure"] == "none" else best["k"]
    ctrl = make_controller(pr, ctx.traj, feedforward=ff, feedback=best["feedback"], k=k,
                           structure="coprime" if k is None else best["structure"],
                           fc_diff=best["fc_diff"], fc_velocity=best["fc_velocity"],
                           **_gains(ctx))
    meta = {"feedback": ctrl.feedback.describe(), "gains_source": ctrl.meta.get("gains_source"),
            "best": best}
    return closed_loop(ctx.runner, pr, ctrl, ctx.traj, engine="fused",
                       seed=res["command_seed"], describe=False, label="best tracking",
                       meta=meta)


# 8 -------------------------------------------------------------------------------------
#: Feedbacks of the linear-analysis stage's comparison, in order
LINEAR_FEEDBACKS = ("viscoelastic", "pd", "lqr")


def _linear_settings(cfg):
    from ..control.system import DEFAULT_K
    return {**_base(cfg), "k": DEFAULT_K, "feedbacks": list(LINEAR_FEEDBACKS),
            "seed": cfg.noise_seeds[0], "feedforward": "mechanical"}


def _linear_task(task) -> tuple:
    """Worker (picklable): python-control's analysis of one feedback's loops (:func:`viscoarm.
    analysis.summary.analyze`) and the closed-loop run of the proposed controller with that
    feedback and the mechanical feedforward on the target -> ``(analysis, Run)``."""
    from ..analysis import summary
    from ..control.system import DEFAULT_K, make_controller
    from ..loop.runner import closed_loop
    p, traj, q0, name, fb, seed, runner = task
    res = summary.analyze(p, posture=q0, k=DEFAULT_K, feedback=fb)
    ctrl = make_controller(p, traj, feedforward="mechanical", feedback=fb, k=DEFAULT_K)
    return res, closed_loop(runner, p, ctrl, traj, seed=seed, describe=False, on_blowup="record")


def _linear_figure(kind: str, params, posture, k, feedback):
    """Stage 8's ``kind`` ("bode" or "nyquist") figure of the loops of
    :func:`viscoarm.analysis.summary.analysis_loops` (built where the figure is drawn:
    python-control's systems cannot be pickled, their inputs can)."""
    from ..analysis import summary
    from ..analysis.plots import bode_figure, nyquist_figure
    loops = summary.analysis_loops(params, posture=posture, k=k, feedback=feedback)
    return (bode_figure if kind == "bode" else nyquist_figure)(loops)


def _linear_analysis(ctx: StageContext) -> dict:
    """Linear analysis (python-control) of the study's loops about the target's start posture,
    and the closed-loop runs of the proposed controller with each feedback on the target."""
    try:
        import control  # noqa: F401
    except ImportError:
        return {"skipped": "python-control is not installed (pip install 'viscoarm[control]')"}
    from ..analysis.lqr import lqr_feedback
    from ..control.feedback import PDFeedback, ViscoelasticFeedback
    from ..control.system import DEFAULT_K, default_feedback_gains
    from ..studies.parallel import run_tasks

    p, traj = ctx.params, ctx.traj
    q0 = np.asarray(traj.q[0], float)
    R, D = ctx.cfg.gains()
    if R is None or D is None:
        R, D = default_feedback_gains(p)
    feedbacks = {"viscoelastic": ViscoelasticFeedback(R, D),
                 "pd": PDFeedback(np.diag(np.asarray(R)), np.diag(np.asarray(D))),
                 "lqr": lqr_feedback(p, q0)}
    analyses, rows = {}, []
    s0 = ctx.cfg.noise_seeds[0]
    # one task per feedback, in the helpers (on a device, here: its runs are measured there)
    local = ctx.runner is not None
    done = run_tasks(_linear_task, [(p, traj, q0, name, fb, s0, ctx.runner)
                                    for name, fb in feedbacks.items()],
                     n_jobs=1 if local else ctx.n_jobs, scheduler=None if local else ctx.scheduler,
                     progress=ctx.progress)
    for (name, fb), (res, run) in zip(feedbacks.items(), done):
        analyses[name] = res
        ctx.save_run(f"linear_{name}", run, feedback=name)
        sat = float(np.mean(run.status != 0))
        rows.append({"feedback": name, "rmse": _flist(run.rmse()), "saturated_fraction": sat,
                     "R": np.asarray(fb.R).tolist(), "D": np.asarray(fb.D).tolist(),
                     **{f"{lp}_{key}": [m[key] for m in res["loops"][lp]["joints"]]
                        for lp in ("feedback", "proposed")
                        for key in ("gain_margin", "phase_margin_deg", "bandwidth_hz")},
                     "gain_limit": res["loops"]["feedback"]["gain_limit"],
                     "critical_k_on_arm": res["critical_k"]["proposed_loop_on_arm"]})
    ve = analyses["viscoelastic"]
    ctx.save_figure("fig_linear_bode", partial(_linear_figure, "bode", p, q0, DEFAULT_K,
                                               feedbacks["viscoelastic"]), paper_figure=None,
                    title="Linear analysis: Bode diagram",
                    caption=f"Beyond the paper: loop transfer of each joint (broken at its "
                            f"input, the other joint's loop closed) of the viscoelastic "
                            f"feedback alone and inside the operator loop (k = {DEFAULT_K:g}), "
                            f"linearised about the start posture with the velocity RC filter and "
                            f"the sampling (zero-order hold, dt = {p.sample_time:g} s); "
                            f"magnitude [dB] and phase [deg] against frequency [Hz] up to the "
                            f"Nyquist frequency.")
    ctx.save_figure("fig_linear_nyquist", partial(_linear_figure, "nyquist", p, q0, DEFAULT_K,
                                                  feedbacks["viscoelastic"]), paper_figure=None,
                    title="Linear analysis: Nyquist curves",
                    caption="Beyond the paper: Nyquist curves of the same loop transfers "
                            "(solid: positive frequencies, dashed: their mirror) around the "
                            "critical point -1 (+).")
    return {"posture_rad": q0.tolist(), "k": DEFAULT_K, "n_modes": ve["n_modes"],
            "analyses": analyses, "comparison": rows, "critical_k": ve["critical_k"],
            "flexible_modes": ve["flexible_modes"], "seed": s0, "feedforward": "mechanical"}


# 9 -------------------------------------------------------------------------------------
#: Frame rate of the report's animation [1/s]; assumed: low, to keep the GIF and its cost small
#: (6 s of motion in 48 frames, about 0.2 MB).
ANIMATION_FPS = 8


def _animation(ctx: StageContext) -> dict:
    runs = load_runs(ctx.inputs["feedforward"], ["ff_none", "ff_mechanical", "ff_svr"])
    runs = {k[3:]: r for k, r in runs.items()}
    ctx.save_animation("anim_fig13", runs, paper_figure=None, title="Figure 13's runs, animated",
                       caption="Figure 13 animated: the arm under the three feedforwards (no "
                               "feedforward, mechanical model, SVR; same feedback and operator "
                               "loop) and the target (x) on its path (dashed), hand traces "
                               "thin; link 2 drawn with its modal deflection, scaled as the "
                               "title says.", fps=ANIMATION_FPS, dpi=55, heading="Figure 13")
    ctx.progress(1)
    return {"fps": ANIMATION_FPS, "of_runs": ["ff_none", "ff_mechanical", "ff_svr"]}


STAGES = (
    Stage("viscoelasticity", "1", "Viscoelasticity, human and scaled (Figures 6, 7)", (),
          _base, _viscoelasticity, lambda c: 2),
    Stage("training", "2", "Training data under PD control (Figure 8)", (),
          lambda c: {**_base(c), "seeds": list(c.noise_seeds)}, _training,
          lambda c: len(c.noise_seeds)),
    Stage("c_sweep", "3", "C-sweep of the SVR feedforward (Table 3, Figure 10)", ("training",),
          _c_sweep_settings, _c_sweep, lambda c: len(c.Cs) * len(c.noise_seeds)),
    Stage("feedforward", "4", "Feedforward comparison (Table 4, Figures 11-13)",
          ("training", "c_sweep"), _feedforward_settings, _feedforward,
          lambda c: 3 * len(c.noise_seeds)),
    Stage("hand_path", "5", "Hand path, target and measured (Figure 14)", ("feedforward",),
          lambda c: {}, _hand_path, lambda c: 1),
    Stage("operator", "6", "Operator design: k sweep and ablation", (), _operator_settings,
          _operator, _operator_units),
    Stage("generalisation", "7a", "Beyond the paper: generalisation to unseen trajectories", (),
          _generalisation_settings, _generalisation, _generalisation_units),
    Stage("autotune", "7b", "Beyond the paper: automatic hyperparameter choice",
          ("training", "c_sweep"), _autotune_settings, _autotune,
          lambda c: 3 * len(c.beyond_seeds)),
    Stage("refinement", "7c", "Beyond the paper: iterative refinement", ("training", "c_sweep"),
          _refinement_settings, _refinement, lambda c: 2 * (c.refinement_iterations + 1)),
    Stage("best_tracking", "7d", "Beyond the paper: best tracking against the encoder floor",
          ("generalisation",), _best_tracking_settings, _best_tracking, _best_tracking_units),
    Stage("linear_analysis", "8", "Beyond the paper: linear analysis and an LQR baseline", (),
          _linear_settings, _linear_analysis, lambda c: len(LINEAR_FEEDBACKS)),
    Stage("animation", "9", "Figure 13's runs, animated", ("feedforward",), lambda c: {},
          _animation, lambda c: 1),
)
STAGE_IDS = tuple(s.id for s in STAGES)


def get_stage(stage_id: str) -> Stage:
    for s in STAGES:
        if s.id == stage_id:
            return s
    raise KeyError(stage_id)
