"""Assemble ``results.json`` from the stage results (layout: ``docs/RESULTS.md``).

Public, stable keys: ``table3`` (list of ``{"C": float, "rmse": [link1, link2]}``) and
``table4`` (list of ``{"feedforward": "none"|"mechanical"|"svr", "rmse": [link1, link2]}``),
RMSE in rad (paper eq. 60), means over the study's noise seeds. Everything else is described in
``docs/RESULTS.md`` and checked by :data:`viscoarm.report.schema.SCHEMA`. Numbers that are not
finite (an unbounded Lipschitz estimate, a diverged run) are written as ``null``.
"""
from __future__ import annotations

import time

from .. import __version__
from . import compare, paper
from ..fileio import finite
from .assumptions import collect_assumptions
from .stages import STAGE_IDS

FORMAT = "viscoarm-results"
FORMAT_VERSION = 1


def study_assumptions(cfg) -> list[dict]:
    """:func:`collect_assumptions` of the study, with the rows a user choice replaced: the
    viscoelasticity entry (``--viscoelasticity``), the integrator (``--integrator``) and the
    trajectory rows (``--trajectory``) are then the user's, not assumptions of ours, and say
    so."""
    rows = collect_assumptions(cfg.params)
    if getattr(cfg, "viscoelasticity", None) is not None:
        for r in rows:
            if r["name"] == "viscoelasticity.entry":
                r.update(value=str(cfg.viscoelasticity), source="--viscoelasticity",
                         why=f"Chosen by the user ({getattr(cfg.human, 'name', '?')}: "
                             f"{getattr(cfg.human, 'citation', '')}), scaled to the robot by "
                             f"the same method as the default entry.")
    if getattr(cfg, "integrator_option", None) is not None:
        for r in rows:
            if r["name"] == "equipment.integrator":
                r.update(source="--integrator", why="Chosen by the user (--integrator); "
                         "exp4 is the default, rk4 the reference, ros2 the fast path of the "
                         "flexible arm (viscoarm.loop.fused).")
    if getattr(cfg, "trajectory_file", None) is not None:
        rows = [r for r in rows if not r["name"].startswith("trajectory.")]
        rows.append({"name": "trajectory.file", "value": str(cfg.trajectory_file), "unit": "-",
                     "source": "--trajectory",
                     "why": "Target trajectory chosen by the user (CSV t, theta1, theta2 "
                            "through a cross-validated smoothing spline onto the controller "
                            "grid); it replaces the default reach in stages 1-6, 7b, 7c. The "
                            "generalisation study (7a) keeps its own reaches."})
    if getattr(cfg, "device", None) is not None:
        rows += device_assumptions()
    return rows


def device_assumptions() -> list[dict]:
    """The assumed values of a study measured on a device: the supervised move to each run's
    start posture (:class:`viscoarm.loop.positioning.MoveSettings`) and the supervisor's freeze
    check of the device runs (:data:`viscoarm.loop.device.FREEZE_TICKS`)."""
    import dataclasses

    from ..loop.device import FREEZE_TICKS
    from ..loop.positioning import MoveSettings
    units = {"speed": "rad/s", "min_duration": "s", "volts": "V", "qd_max": "rad/s",
             "tolerance": "counts", "settle_ticks": "-", "timeout": "s", "frequency": "Hz",
             "damping": "-", "integral_time": "s", "integral_volts": "V"}
    doc = MoveSettings.__doc__
    rows = []
    for f in dataclasses.fields(MoveSettings):
        value = getattr(MoveSettings(), f.name)
        lines = doc.split(f"    {f.name} :", 1)[-1].split("\n")[1:]
        para = []
        for line in lines:
            if not line.startswith("        "):
                break
            para.append(line.strip())
        why = " ".join(para)
        rows.append({"name": f"device.move.{f.name}", "unit": units.get(f.name, "-"),
                     "value": list(value) if isinstance(value, tuple) else value,
                     "source": "viscoarm.loop.positioning.MoveSettings", "why": why})
    rows.append({"name": "device.freeze_ticks", "value": FREEZE_TICKS, "unit": "readings",
                 "source": "viscoarm.loop.device.FREEZE_TICKS",
                 "why": "Readings with unchanged counts under 1 V or more before the supervisor "
                        "suspects a frozen encoder in a device run (the default 10 is computed "
                        "for the paper preset from rest; slow reversals of a heavier arm with "
                        "more friction hold a count longer)."})
    return rows


def best_tracking_command(cfg, data: dict, out) -> str:
    """The ``viscoarm run`` line of the best configuration, runnable from any directory: the
    model file as published under ``out/models`` and the preset and trajectory files as absolute
    paths (:func:`viscoarm.studies.best_tracking.command_line`)."""
    from pathlib import Path
    from ..studies.best_tracking import command_line
    out = Path("viscoarm-results" if out is None else out).resolve()
    stem = data.get("model_stem")
    model = None if stem is None else out / "models" / f"{stem}.npz"
    preset = cfg.preset
    if preset != "paper" and Path(preset).is_file():
        preset = str(Path(preset).resolve())
    traj = (str(Path(cfg.trajectory_file).resolve()) if cfg.trajectory_file is not None
            else None)
    return command_line(data["best"], model_path=model, preset=preset, trajectory=traj,
                        seed=data["command_seed"])


def build_results(cfg, traj, entries: dict, stage_records: list, total_wall_s: float,
                  out=None, device: dict | None = None) -> dict:
    """The results.json document.

    Parameters
    ----------
    cfg : StudyConfig
    traj : Trajectory
        The target trajectory (its meta is recorded).
    entries : dict
        Stage id -> CacheEntry of every stage that finished (computed or cached).
    stage_records : list of dict
        ``{"id", "number", "title", "status", "wall_s", "compute_s", "key", "error"}``.
    total_wall_s : float
        Wall time of this invocation so far [s].
    out : str or Path, optional
        The output folder (for the absolute model paths of the best-tracking command).
    device : dict, optional
        :meth:`viscoarm.loop.device.DeviceRunner.describe` of a study measured on a device:
        ``results["device"]``, with the runs each stage measured there (``stages``).
    """
    from ..control.system import DEFAULT_K

    out_dir = out
    meta_keys = ("figures", "runs", "datasets", "models", "device_runs")
    d = {sid: {k: v for k, v in e.data.items() if k not in meta_keys}
         for sid, e in entries.items()}
    out = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "version": __version__,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "complete": (len(stage_records) == len(STAGE_IDS)
                     and all(r["status"] in ("computed", "cached") for r in stage_records)),
        "study": {**cfg.to_dict(), "trajectory": {"name": traj.name, "n_steps": traj.n_steps,
                                                  "dt": traj.dt, **traj.meta}},
        "params": cfg.params.to_dict(),
        "assumptions": study_assumptions(cfg),
        "paper": paper.as_json(),
        "table3": [], "table4": [], "chosen_C": None,
    }
    if device is not None or cfg.device is not None:
        out["device"] = {**(device or {"url": cfg.device}),
                         "stages": {sid: e.data.get("device_runs") for sid, e in entries.items()}}
    cmp: dict = {}
    if "viscoelasticity" in d:
        out["viscoelasticity"] = d["viscoelasticity"]
    if "training" in d:
        out["training"] = d["training"]
    if "c_sweep" in d:
        c = d["c_sweep"]
        out["table3"] = [{"C": r["C"], "rmse": r["rmse"]} for r in c["rows"]]
        out["chosen_C"] = c["chosen_C"]
        out["c_sweep"] = {k: c[k] for k in ("rows", "chosen_C", "seeds", "test_seeds")}
        cmp["table3"] = compare.table3(c["rows"], len(c["seeds"]))
    if "feedforward" in d:
        f = d["feedforward"]
        out["table4"] = [{"feedforward": r["feedforward"], "rmse": r["rmse"]} for r in f["rows"]]
        out["feedforward"] = {k: f[k] for k in ("rows", "C", "seeds")}
        out["feedforward"]["models"] = list(entries["feedforward"].data["models"].values())
        cmp["table4"] = compare.table4(f["rows"], d.get("c_sweep", {}).get("rows"),
                                       d.get("c_sweep", {}).get("chosen_C"))
    if "hand_path" in d:
        out["hand_path"] = {"rows": d["hand_path"]["rows"]}
    if "operator" in d:
        o = d["operator"]
        out["operator"] = {"k_sweep": o["k_sweep"], "ablation": o["ablation"], "k": DEFAULT_K}
        cmp["operator"] = compare.operator(o["k_sweep"]["rows"], o["k_sweep"]["k_crit"],
                                           o["ablation"]["rows"], DEFAULT_K)
    beyond = {}
    for sid in ("generalisation", "autotune", "refinement", "best_tracking"):
        if sid in d:
            beyond[sid] = d[sid]
    if "best_tracking" in d:
        beyond["best_tracking"] = {**d["best_tracking"],
                                   "command": best_tracking_command(cfg, d["best_tracking"],
                                                                    out_dir)}
        if cfg.viscoelasticity is not None:
            beyond["best_tracking"]["command_note"] = (
                "viscoarm run has no --viscoelasticity option: the command runs the default "
                "feedback gains, the study used the chosen entry's")
    out["beyond"] = beyond
    if "generalisation" in d:
        cmp["generalisation"] = compare.generalisation(d["generalisation"])
        if d["generalisation"].get("heldout"):
            cmp["heldout"] = compare.heldout(d["generalisation"]["heldout"])
    if "best_tracking" in d:
        cmp["best_tracking"] = compare.best_tracking(d["best_tracking"])
    if "autotune" in d:
        cmp["autotune"] = compare.autotune(d["autotune"]["rows"])
    if "refinement" in d:
        cmp["refinement"] = compare.refinement(d["refinement"]["rows"],
                                               d["refinement"].get("rows_no_operator"),
                                               d["refinement"].get("k"))
    if "linear_analysis" in d:
        out["linear_analysis"] = d["linear_analysis"]
    if "animation" in d:
        out["animation"] = d["animation"]
    out["comparisons"] = cmp
    out["figures"] = [{**f, "stage": sid} for sid, e in entries.items()
                      for f in e.data.get("figures", [])]
    out["runs"] = [{"name": name, "stage": sid, **rec, "file": f"runs/{sid}/{name}"}
                   for sid, e in entries.items() for name, rec in e.data.get("runs", {}).items()]
    out["datasets"] = [{"name": name, "stage": sid, **rec} for sid, e in entries.items()
                       for name, rec in e.data.get("datasets", {}).items()]
    out["stages"] = stage_records
    out["timings"] = {"stages": {r["id"]: r["wall_s"] for r in stage_records},
                      "total_wall_s": total_wall_s}
    out["wall_time_s"] = total_wall_s
    return finite(out)
