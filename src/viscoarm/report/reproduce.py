"""``reproduce``: the paper's whole study in one call.

Runs the stages of :mod:`viscoarm.report.stages` in order, each taken from the stage cache
(``DIR/cache``) when a valid entry with the same configuration key exists, else computed and
stored. Then publishes the outputs::

    DIR/results.json          every table as data (docs/RESULTS.md), written last
    DIR/results.schema.json   its JSON schema
    DIR/report.html           self-contained report
    DIR/figures/*.png         the figures
    DIR/runs/<stage>/*.csv    one CSV (+ JSON metadata) per closed-loop run
    DIR/datasets/*.csv        training datasets (+ JSON sidecars)
    DIR/models/*.npz          SVR model files (viscoarm.learning.save_model format)
    DIR/cache/                the stage cache (safe to delete: everything is recomputed) and
                              the study memo of the warm path (:mod:`viscoarm.report.warm`)

Killed at any point, the folder never holds a ``results.json`` or ``report.html`` that looks
complete and is not: both are removed before the outputs are republished and written
atomically at the end (report first, results.json last). A stage that fails (an exception in
its building blocks) is recorded with its error, the stages that need it are skipped, the
others still run, and ``results.json`` says ``"complete": false``.
"""
from __future__ import annotations

import os
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from ..errors import ParameterError, ViscoarmError
from ..fileio import atomic_write_json, atomic_write_text
from .cache import StageCache, make_readable, publish
from .config import StudyConfig, check_options, make_config, stage_key

RESULTS = "results.json"
REPORT = "report.html"
SCHEMA_FILE = "results.schema.json"
MANAGED = ("figures", "runs", "datasets", "models")


class NullReporter:
    """Progress sink that shows nothing (the API default)."""

    def stage_start(self, stage, total):
        pass

    def stage_progress(self, stage, done):
        pass

    def stage_end(self, stage, record):
        pass


def check_out_dir(out) -> Path:
    """``out`` as a Path to a folder that exists or can be created.

    Raises
    ------
    ParameterError
        If ``out`` (or one of its parents) is an existing file.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out: expected a folder (new or existing), got the file "
                             f"{str(out)!r}")
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            raise ParameterError(f"--out: expected a folder path, got {str(out)!r} under the "
                                 f"file {str(parent)!r}")
    return out


def check_scheduler(address: str, timeout: str = "3s") -> None:
    """Fail early, with one line, if the Dask scheduler at ``address`` cannot be reached (else
    every stage would fail on it in turn)."""
    try:
        from distributed import Client
    except ImportError:
        raise ParameterError("--scheduler: expected dask[distributed] installed (pip install "
                             "'viscoarm[dask]'), got ImportError") from None
    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ParameterError(f"--scheduler: expected a reachable Dask scheduler address, got "
                             f"{address!r} ({exc.__class__.__name__})") from None
    client.close()


def _needs_failed(stage, records: dict) -> str | None:
    for n in stage.needs:
        r = records.get(n)
        if r is None or r["status"] in ("failed", "skipped"):
            return n
    return None


def run_stages(cfg: StudyConfig, out: Path, *, reporter=None, only=None) -> tuple[dict, list]:
    """Run (or load) every stage; returns ``(entries by id, stage records)``.

    Parameters
    ----------
    cfg : StudyConfig
    out : Path
        Output folder (the cache is ``out / "cache"``).
    reporter : object, optional
        ``stage_start(stage, total)``, ``stage_progress(stage, done)``,
        ``stage_end(stage, record)``.
    only : sequence of str, optional
        Run these stages and the stages they need, no others.
    """
    from .stages import STAGES, StageContext

    reporter = reporter or NullReporter()
    cache = StageCache(out / "cache")
    traj = cfg.target_trajectory()
    wanted = None
    if only is not None:
        wanted = set()
        by_id = {s.id: s for s in STAGES}
        todo = list(only)
        while todo:
            sid = todo.pop()
            if sid not in by_id:
                raise ParameterError(f"stages: expected names among "
                                     f"{', '.join(by_id)}, got {sid!r}")
            if sid not in wanted:
                wanted.add(sid)
                todo += list(by_id[sid].needs)
    entries, records, keys = {}, {}, {}
    if cfg.n_jobs != 1 and cfg.scheduler is None:
        # forked helpers are made now, before the writer thread exists (spawned ones start
        # at the first stage that computes, see _run_stage)
        from ..studies.parallel import fork_helpers
        fork_helpers(cfg.n_jobs if cfg.n_jobs > 0 else (os.cpu_count() or 1))
    # files (runs, figures) are written on one thread of their own, in order, then the stage's
    # entry is committed there: the next stage starts meanwhile; a stage that needs another
    # waits for that one's commit
    writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="viscoarm-writer")
    pending = {}

    def settle(sid):
        fut = pending.pop(sid, None)
        if fut is None:
            return
        try:
            entries[sid] = fut.result()
        except Exception as exc:          # a write or the commit failed: the stage did
            msg = " ".join(str(exc).split()) or exc.__class__.__name__
            records[sid].update(status="failed", error=f"{exc.__class__.__name__}: {msg}")
            records[sid]["traceback"] = "".join(traceback.format_exception(exc, limit=6))

    try:
        for stage in STAGES:
            if wanted is not None and stage.id not in wanted:
                continue
            for n in stage.needs:
                settle(n)
            _run_stage(stage, cfg, cache, traj, reporter, entries, records, keys, writer,
                       pending, StageContext)
        for sid in list(pending):
            settle(sid)
    finally:
        writer.shutdown(wait=True, cancel_futures=True)
    entries = {st.id: entries[st.id] for st in STAGES if st.id in entries}    # stage order
    return entries, list(records.values())


def _run_stage(stage, cfg, cache, traj, reporter, entries, records, keys, writer, pending,
               StageContext) -> None:
    """Load one stage from the cache, or compute it and hand its commit to ``writer``."""
    t0 = time.perf_counter()
    rec = {"id": stage.id, "number": stage.number, "title": stage.title, "status": None,
           "wall_s": 0.0, "compute_s": None, "key": "", "error": None}
    missing = _needs_failed(stage, records)
    if missing is not None:
        rec.update(status="skipped", error=f"needs stage {missing!r}, which did not finish")
        records[stage.id] = rec
        reporter.stage_start(stage, 1)
        reporter.stage_end(stage, rec)
        return
    upstream = {n: keys[n] for n in stage.needs}
    key = stage_key(stage.id, stage.settings(cfg), upstream)
    keys[stage.id] = key
    rec["key"] = key
    entry, why = cache.load(stage.id, key)
    if entry is None and cfg.n_jobs != 1 and cfg.scheduler is None:
        # the first stage to compute: where helpers are fresh interpreters, start them now,
        # so that their start-up overlaps with this process's work (forked helpers need none)
        from ..studies.parallel import start_helpers
        start_helpers(cfg.n_jobs if cfg.n_jobs > 0 else (os.cpu_count() or 1),
                      "viscoarm.studies.spec:warm_worker", cfg.params)
    if entry is not None:
        reporter.stage_start(stage, 1)
        reporter.stage_progress(stage, 1)
        rec.update(status="cached", compute_s=entry.compute_s)
        entries[stage.id] = entry
    else:
        total = stage.units(cfg)
        reporter.stage_start(stage, total)
        folder = cache.begin(stage.id, key)
        ctx = StageContext(cfg=cfg, traj=traj, folder=folder,
                           inputs={n: entries[n] for n in stage.needs},
                           progress=lambda done, _s=stage: reporter.stage_progress(_s, done),
                           writer=writer)
        try:
            data = stage.compute(ctx)
            data = _finite({**data, "runs": ctx.runs, "figures": ctx.figures,
                            "datasets": ctx.datasets, "models": ctx.models})
            compute_s = time.perf_counter() - t0
            writes = list(ctx.pending)

            def commit(sid=stage.id, data=data, compute_s=compute_s):
                for f in writes:           # done already (one thread, in order); a failed
                    f.result()             # write fails the stage here
                return cache.commit(sid, key, data, compute_s)
            pending[stage.id] = writer.submit(commit)
            rec.update(status="computed", compute_s=compute_s)
        except KeyboardInterrupt:
            raise
        except Exception as exc:      # recorded, reported, the study goes on
            msg = " ".join(str(exc).split()) or exc.__class__.__name__
            rec.update(status="failed", error=f"{exc.__class__.__name__}: {msg}")
            rec["traceback"] = traceback.format_exc(limit=6)
    rec["wall_s"] = time.perf_counter() - t0
    records[stage.id] = rec
    reporter.stage_end(stage, rec)


def _finite(obj):
    from ..fileio import finite
    return finite(obj)


def _publish(out: Path, entries: dict) -> None:
    """Link every artefact of the study into the output folder; drop stale managed files."""
    keep = set()
    for sid, e in entries.items():
        for rel in e.artefacts:
            top = rel.split("/", 1)[0]
            if top == "runs":
                dst = out / "runs" / sid / rel.split("/", 1)[1]
            else:
                dst = out / rel
            publish(e.path(rel), dst)
            keep.add(dst.resolve())
    for sub in MANAGED:
        root = out / sub
        if not root.is_dir():
            continue
        for p in root.rglob("*"):
            if p.is_file() and p.suffix in (".csv", ".json", ".png", ".npz", ".tmp") \
                    and p.resolve() not in keep:
                p.unlink()


def reproduce(out="viscoarm-results", *, preset: str = "paper", seed: int = 0,
              quick: bool = False, n_jobs: int | None = None, scheduler: str | None = None,
              reporter=None, only=None, viscoelasticity=None, trajectory=None,
              integrator: str | None = None) -> dict:
    """Run the study and write the output folder (module docstring); returns results.json's
    content.

    Parameters
    ----------
    out : str or Path
        Output folder (created if needed; an existing one is reused: its cache too).
    preset : str
        Preset name or parameter TOML file.
    seed : int
        Study seed (>= 0).
    quick : bool
        Reduced study (:mod:`viscoarm.report.config`).
    n_jobs : int, optional
        Local workers (default 1 quick, 2 full).
    scheduler : str, optional
        Dask scheduler address.
    reporter : object, optional
        Progress sink (see :func:`run_stages`); :class:`viscoarm.report.terminal.RichReporter`
        shows rich progress bars.
    only : sequence of str, optional
        Stage ids to run (with what they need); the report then covers those only.
    viscoelasticity : str or path, optional
        Viscoelasticity entry (``viscoarm viscoelasticity list``) or user TOML file, scaled to
        the robot for the feedback gains (default: the default entry).
    trajectory : str or path, optional
        Target trajectory CSV (``t, theta1, theta2`` in s, rad) replacing the default reach.
    integrator : {"rk4", "ros2"}, optional
        The simulated arm's integrator (default: the preset's; see :func:`make_config`).

    Raises
    ------
    ParameterError, InputFileError
        Bad preset, seed, job count, viscoelasticity, trajectory file, output folder or
        unreachable scheduler (before any stage runs).

    Examples
    --------
    >>> import tempfile
    >>> import viscoarm as va
    >>> res = va.reproduce(tempfile.mkdtemp(), quick=True, only=["c_sweep"])
    >>> [(s["id"], s["status"]) for s in res["stages"] if s["status"] != "not requested"]
    [('training', 'computed'), ('c_sweep', 'computed')]
    >>> [r["C"] for r in res["table3"]]                      # the quick C-sweep
    [100.0, 1.0, 0.1, 0.01]
    """
    from . import warm

    t_start = time.perf_counter()
    out = check_out_dir(out)
    inputs = {"preset": preset, "seed": seed, "quick": quick,
              "viscoelasticity": viscoelasticity, "trajectory": trajectory,
              "integrator": integrator}
    reporter = reporter or NullReporter()
    if only is None and scheduler is None:      # every stage cached: the warm path
        jobs = check_options(seed=seed, quick=quick, n_jobs=n_jobs, scheduler=None,
                             integrator=integrator)
        memo_key = warm.memo_key(**inputs)
        memo = warm.read_memo(out / "cache", memo_key)
        found = memo and warm.warm_stages(StageCache(out / "cache"), memo, reporter)
        if found:
            entries, records = found
            _unpublish(out)
            _publish(out, entries)
            results = warm.warm_results(memo, records, n_jobs=jobs, scheduler=None)
            return _write_outputs(out, results, records, t_start)
    cfg = make_config(preset, seed=seed, quick=quick, n_jobs=n_jobs, scheduler=scheduler,
                      viscoelasticity=viscoelasticity, trajectory=trajectory,
                      integrator=integrator)
    if cfg.scheduler is not None:
        check_scheduler(cfg.scheduler)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"--out: expected a folder that can be created, got {str(out)!r} "
                             f"({exc.__class__.__name__}: {exc.strerror or exc})")
    entries, records = run_stages(cfg, out, reporter=reporter, only=only)
    _unpublish(out)
    _publish(out, entries)
    from .results import build_results
    traj = cfg.target_trajectory()
    public_records = [{k: v for k, v in r.items() if k != "traceback"} for r in records]
    results = build_results(cfg, traj, entries, public_records, time.perf_counter() - t_start)
    results = _write_outputs(out, results, records, t_start)
    if only is None and results["complete"]:
        warm.write_memo(out / "cache", warm.memo_key(**inputs), public_records, results)
    return results


def _unpublish(out: Path) -> None:
    """Remove results.json and report.html: nothing complete-looking while republishing."""
    for name in (RESULTS, REPORT):
        p = out / name
        if p.exists():
            p.unlink()


def _write_outputs(out: Path, results: dict, records: list, t_start: float) -> dict:
    """Validate ``results`` and write the schema, the failed stages' tracebacks, report.html and
    results.json (last); returns ``results`` with the total wall time filled in."""
    from .html import render
    from .schema import SCHEMA, validate

    errors = validate(results, SCHEMA)
    if errors:      # our own bug: never write a results.json that breaks its schema
        raise ViscoarmError("results.json: expected a document valid against its schema, got "
                            f"{len(errors)} error(s), first: {errors[0]}")
    atomic_write_json(out / SCHEMA_FILE, SCHEMA)
    for r in records:                        # tracebacks of failed stages, for debugging
        if "traceback" in r:
            atomic_write_text(out / "cache" / "errors" / f"{r['id']}.txt", r["traceback"])
    results["wall_time_s"] = results["timings"]["total_wall_s"] = time.perf_counter() - t_start
    atomic_write_text(out / REPORT, render(results, out))
    atomic_write_json(out / RESULTS, results)
    for name in (SCHEMA_FILE, REPORT, RESULTS):
        make_readable(out / name)
    return results
