"""``reproduce``: the paper's whole study in one call.

Runs the stages of :mod:`viscoarm.report.stages` (in their order, except that a stage whose
needs are still being written lets one that needs nothing pending go first: :func:`next_stage`),
each taken from the stage cache (``DIR/cache``) when a valid entry with the same configuration
key exists, else computed and stored. Then publishes the outputs::

    DIR/results.json          every table as data (docs/RESULTS.md), written last
    DIR/results.schema.json   its JSON schema
    DIR/report.html           self-contained report
    DIR/figures/*.png         the figures
    DIR/runs/<stage>/*.csv    one CSV (+ JSON metadata) per closed-loop run
    DIR/datasets/*.csv        training datasets (+ JSON sidecars)
    DIR/models/*.npz          SVR model files (viscoarm.learning.save_model format)
    DIR/cache/                the stage cache (safe to delete: everything is recomputed) and
                              the study memo of the warm path (:mod:`viscoarm.report.warm`)
    DIR/.viscoarm-manifest.json  every file the study published, with its SHA-256
    DIR/.viscoarm.lock        held while a study writes the folder

Nothing lost (:mod:`.publication`): the study removes and replaces only files it wrote itself,
those its manifest lists with the content it gave them. A file of yours in ``figures/``, ``runs/``, ``datasets/``
or ``models/`` (or at the name of one of ours, with other content) is left as it is: a name
the new study needs and that holds a file it did not write stops the study before anything is
published (one line, exit code 2), a stale file of an earlier study that was changed since is
kept. A folder written before manifests existed is adopted from the files its ``results.json``
lists. A second study into a folder that another one is writing stops at once (the lock), with
one line and nothing touched.

The previous ``results.json`` and ``report.html`` stay in place until the new ones are complete:
the new results are built and checked against their schema before anything is published, then
the artefacts are published, then ``report.html`` and, last, ``results.json`` replace the old
ones atomically. Killed or failing (an operating-system error on an output ends in one line,
exit code 2) at any point before that, the folder keeps the last complete study's documents. A
stage that fails (an exception in its building blocks) is recorded with its error, the stages
that need it are skipped, the others still run, and ``results.json`` says
``"complete": false``.

On a device (``device=URL``) every run is measured there (:mod:`viscoarm.loop.device`): the
device is connected before the first stage (its counts per revolution checked against the
preset), the runs of a stage are kept one by one in ``DIR/cache/journal/<stage>-<key>/`` as they
complete (:mod:`viscoarm.loop.journal`; removed when the stage is committed), so a study killed
mid-stage and run again keeps every completed run and continues from the next; a safety fault
(the device gone, a move that does not settle) stops the study at once with exit code 3, the
finished stages and the kept runs in place, ``results.json`` and ``report.html`` not touched.

A cache entry that is tampered with, truncated or malformed (:mod:`.cache`; also one whose
tables do not build a valid results document on their own) is computed again, with a one-line
warning naming the entry and the reason.
"""
from __future__ import annotations

import contextlib
import json
import os
import time
import traceback
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from ..errors import OutputError, ParameterError, SafetyFault, ViscoarmError
from ..fileio import atomic_write_text, folder_lock
from .cache import StageCache, safe_artefact_path
from .config import StudyConfig, check_options, make_config, stage_key
from .publication import REPORT, RESULTS, SCHEMA_FILE, publish_study



class StudyWarning(UserWarning):
    """Something the study worked around (a damaged cache entry recomputed, a changed file
    kept); the CLI prints it as one line ``viscoarm: warning: ...``."""


class NullReporter:
    """Progress sink that shows nothing but warnings (the API default: :class:`StudyWarning`
    through :mod:`warnings`)."""

    def stage_start(self, stage, total):
        pass

    def stage_progress(self, stage, done):
        pass

    def stage_end(self, stage, record):
        pass

    def warning(self, message: str) -> None:
        warnings.warn(message, StudyWarning, stacklevel=3)


def _note(reporter, message: str) -> None:
    """A one-line note for the user (the reporter's ``note`` if it has one)."""
    fn = getattr(reporter, "note", None)
    if callable(fn):
        fn(message)


def _warn(reporter, message: str) -> None:
    fn = getattr(reporter, "warning", None)
    if callable(fn):
        fn(message)
    else:
        NullReporter().warning(message)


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


def run_stages(cfg: StudyConfig, out: Path, *, reporter=None, only=None,
               runner=None) -> tuple[dict, list]:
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
    runner : DeviceRunner, optional
        Where the stages' runs execute (None: the simulated arm); its journal is set per
        computed stage (module docstring).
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
    todo = [st for st in STAGES if wanted is None or st.id in wanted]
    drawer = None
    if cfg.n_jobs != 1 and cfg.scheduler is None and runner is None:
        from ..studies.parallel import helper_start_method
        if helper_start_method() == "fork" and _any_to_compute(todo, cfg, cache):
            drawer = _prepare_forks(cfg)
    try:
        _run_all(cfg, out, cache, traj, reporter, todo, entries, records, keys, runner,
                 drawer, StageContext)
    finally:
        if drawer is not None:
            drawer.close()
    entries = {st.id: entries[st.id] for st in STAGES if st.id in entries}    # stage order
    return entries, [records[st.id] for st in STAGES if st.id in records]


def _any_to_compute(stages, cfg, cache) -> bool:
    """Whether one of ``stages`` (in study order, each after its needs) has no cache entry:
    a cheap look (an entry that is there but turns out invalid is computed all the same,
    without the start-up work of :func:`_prepare_forks`)."""
    from .cache import ENTRY
    keys = {}
    for st in stages:
        keys[st.id] = stage_key(st.id, st.settings(cfg), {n: keys[n] for n in st.needs})
        if not os.path.lexists(cache.folder(st.id, keys[st.id]) / ENTRY):
            return True
    return False


def _prepare_forks(cfg):
    """Before a study with forked helpers forks them: what they would each load themselves,
    loaded once here, and the drawing process (returned; None where it cannot be made)."""
    import threading
    from .drawing import FigureProcess
    from ..studies.spec import warm_worker
    # imported here, on this thread, before any other starts, rather than by each forked
    # process: matplotlib (this process draws on its writer thread too) and python-control
    # (stage 8's analyses in the helpers, its figures in the drawing process): 1 s per
    # process, measured; stage 8 gained nothing from two jobs
    from . import figures  # noqa: F401
    try:
        import control  # noqa: F401
    except ImportError:
        pass
    drawer = None
    # forked first, and only from a process of one thread (a second study in a process whose
    # helper pool, threads included, lives on draws on its writer thread instead)
    if threading.active_count() == 1:
        try:
            drawer = FigureProcess()
        except OSError:        # no temporary folder, no semaphores (/dev/shm): drawn here
            drawer = None
    # the compiled loop loaded by a short run, so that each forked helper starts with it
    # loaded instead of loading it itself (0.7 s each, measured). Only a head start: if it
    # fails, the stage whose runs meet the fault reports it
    try:
        warm_worker(cfg.params)
    except Exception:
        pass
    return drawer


def _run_all(cfg, out, cache, traj, reporter, todo, entries, records, keys, runner, drawer,
             StageContext) -> None:
    """The stages of ``todo``, computed or loaded, into ``entries`` and ``records``."""
    if cfg.n_jobs != 1 and cfg.scheduler is None:
        # forked helpers are made now, before the writer thread exists (spawned ones start
        # at the first stage that computes, see _run_stage)
        from ..studies.parallel import fork_helpers
        fork_helpers(cfg.n_jobs if cfg.n_jobs > 0 else (os.cpu_count() or 1))
    # files (runs, figures) are written on one thread of their own, in order, then the stage's
    # entry is committed there: the next stage starts meanwhile; a stage that needs another
    # waits for that one's commit. Not on a device: its runs are paced by the device (a real
    # arm by the wall clock), and a second Python thread drawing figures would take the
    # interpreter from the loop for milliseconds at a time, so there the files are written
    # in turn, on this thread.
    writer = (None if runner is not None else
              ThreadPoolExecutor(max_workers=1, thread_name_prefix="viscoarm-writer"))
    pending = {}

    def settle(sid):
        fut = pending.pop(sid, None)
        if fut is None:
            return
        try:
            entries[sid] = fut.result()
        except OutputError:               # an output cannot be written: the study stops
            raise
        except Exception as exc:          # a write or the commit failed: the stage did
            msg = " ".join(str(exc).split()) or exc.__class__.__name__
            records[sid].update(status="failed", error=f"{exc.__class__.__name__}: {msg}")
            records[sid]["traceback"] = "".join(traceback.format_exception(exc, limit=6))

    if drawer is not None:
        todo = drawing_first(todo)
    try:
        while todo:
            stage = next_stage(todo, records, pending)
            todo.remove(stage)
            for n in stage.needs:
                settle(n)
            _run_stage(stage, cfg, cache, traj, reporter, entries, records, keys, writer,
                       pending, StageContext, runner, out, drawer=drawer)
        for sid in list(pending):
            settle(sid)
    finally:     # also when the study stops (a fault, Ctrl-C, an output error): the commits of
        if writer is not None:        # the stages that finished are made, not dropped
            writer.shutdown(wait=True)


#: Stages whose work is drawing (with a drawing process, all of it is done there).
DRAWING_STAGES = ("animation",)


def drawing_first(stages: list) -> list:
    """``stages`` with each of :data:`DRAWING_STAGES` moved to just after the last stage it
    needs: with a drawing process, its drawing (the animation: about 1 s) then overlaps the
    stages after it, instead of being the study's last second. The order changes no number
    (:func:`next_stage`)."""
    out = [st for st in stages if st.id not in DRAWING_STAGES]
    for st in stages:
        if st.id in DRAWING_STAGES:
            at = max((i + 1 for i, o in enumerate(out) if o.id in st.needs), default=0)
            out.insert(at, st)
    return out


def next_stage(todo: list, records: dict, pending: dict):
    """The stage to run next: the first of ``todo`` (in study order) whose needs have all run
    and are committed (``records`` holds the stages that ran, ``pending`` the futures of the
    commits not settled yet); if none is, the first of ``todo``, which then waits for its needs.

    So while a stage waits for the commit of one it needs (whose runs and figures the writer
    thread is still writing: 0.6-1.2 s after training, the C-sweep and the feedforward stage,
    measured), a stage that needs nothing pending computes, and the helper processes are not
    idle meanwhile. The order does not change a number: every stage computes from its settings
    and its inputs only (the results of the two orders are compared in the tests). Without a
    writer thread (on a device) every commit is made at once, so the order is the study's."""
    for st in todo:
        if all(n in records and (n not in pending or pending[n].done()) for n in st.needs):
            return st
    return todo[0]


def _run_stage(stage, cfg, cache, traj, reporter, entries, records, keys, writer, pending,
               StageContext, runner=None, out=None, drawer=None) -> None:
    """Load one stage from the cache, or compute it and hand its commit to ``writer``; with a
    device ``runner``, the stage's runs are journalled (a killed study keeps them) and the
    journal is removed once the stage's entry is committed."""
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
    if entry is not None:
        problem = entry_problem(cfg, traj, entry)
        if problem is not None:
            entry, why = None, problem
    if entry is None and why != "not cached":
        _warn(reporter, f"cache entry {cache.folder(stage.id, key).name}: {why}; computing "
                        f"the stage again")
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
                           writer=writer, runner=runner, drawer=drawer)
        journal = None
        if runner is not None:
            from ..loop.journal import RunJournal
            journal = runner.journal = RunJournal(out / "cache" / "journal" /
                                                  f"{stage.id}-{key[:16]}")
        # matplotlib (Agg) and pyplot are imported on this thread before the first figure is
        # handed to the writer thread: else the writer's matplotlib.use("Agg") races a pyplot
        # import here (python-control imports pyplot; measured: stage 1 failed, "partially
        # initialized module 'matplotlib.pyplot' has no attribute 'switch_backend'", in fresh
        # processes). Not before: a study whose stages all come from the cache draws nothing
        from . import figures  # noqa: F401
        try:
            data = stage.compute(ctx)
            data = {**data, "runs": ctx.runs, "figures": ctx.figures,
                    "datasets": ctx.datasets, "models": ctx.models}
            if journal is not None:      # what this stage measured on the device
                data["device_runs"] = {"url": runner.url, "measured": journal.measured,
                                       "replayed": journal.replayed}
            data = _finite(data)
            compute_s = time.perf_counter() - t0
            writes = list(ctx.pending)

            def commit(sid=stage.id, data=data, compute_s=compute_s):
                for f in writes:           # done already (one thread, in order); a failed
                    f.result()             # write fails the stage here
                entry = cache.commit(sid, key, data, compute_s)
                if journal is not None:    # the stage's runs are in its entry now
                    journal.remove()
                return entry
            if writer is None:
                entries[stage.id] = commit()
            else:
                pending[stage.id] = writer.submit(commit)
            rec.update(status="computed", compute_s=compute_s)
        except (KeyboardInterrupt, OutputError, SafetyFault):  # no output, no device: stop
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


def _referenced_files(data: dict) -> list[str]:
    """Every artefact a stage's data points to (figures, runs' CSV and JSON, datasets and
    their sidecars, models)."""
    files = []
    for kind in ("figures", "runs", "datasets", "models"):
        recs = data.get(kind, [] if kind == "figures" else {})
        items = recs if kind == "figures" else list(recs.values()) if isinstance(recs, dict) \
            else None
        if items is None:
            raise TypeError(f"{kind}: expected {'a list' if kind == 'figures' else 'an object'}")
        for r in items:
            f = r.get("file") if isinstance(r, dict) else None
            if not isinstance(f, str):
                raise TypeError(f"{kind} record without a file name")
            if kind == "runs":
                files += [f + ".csv", f + ".json"]
            elif kind == "datasets":
                files += [f, f.rsplit(".", 1)[0] + ".json"]
            else:
                files.append(f)
    return files


def entry_problem(cfg: StudyConfig, traj, entry) -> str | None:
    """Why a cached entry whose hashes check cannot be used, or None: every file its data
    refers to must be one of its checked artefacts, and its tables alone must build a results
    document valid against the schema and a report page (so a malformed entry is recomputed
    instead of failing the study after a long run, or on every rerun)."""
    from .html import render
    from .results import build_results
    from .schema import SCHEMA, validate
    try:
        arts = set(entry.artefacts)
        for f in _referenced_files(entry.data):
            if safe_artefact_path(f) is None or f not in arts:
                return f"malformed entry: it refers to {f[:80]!r}, not one of its checked files"
        res = build_results(cfg, traj, {entry.stage: entry}, [], 0.0)
        errors = validate(res, SCHEMA)
        if errors:
            return f"malformed entry: {errors[0][:160]}"
        render(res, entry.folder)
    except Exception as exc:     # noqa: BLE001  (whatever the data makes the builders raise)
        return f"malformed entry ({exc.__class__.__name__}: {' '.join(str(exc).split())[:120]})"
    return None


def reproduce(out="viscoarm-results", *, preset: str = "paper", seed: int = 0,
              quick: bool = False, n_jobs: int | None = None, scheduler: str | None = None,
              reporter=None, only=None, viscoelasticity=None, trajectory=None,
              integrator: str | None = None, device: str | None = None, key=None) -> dict:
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
    integrator : {"exp4", "rk4", "ros2"}, optional
        The simulated arm's integrator (default: the preset's; see :func:`make_config`).
    device : str, optional
        ``udp://HOST:PORT``: measure every run on that device (module docstring).
    key : bytes, optional
        Shared key of an authenticating device.

    Raises
    ------
    ParameterError, InputFileError
        Bad preset, seed, job count, viscoelasticity, trajectory file, output folder,
        unreachable scheduler, or a device that does not answer or reports other counts per
        revolution than the preset (before any stage runs).
    SafetyFault
        A safety fault on the device (exit code 3): the study stops, what was measured is kept.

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
              "integrator": integrator, "out": out}
    reporter = reporter or NullReporter()
    if only is None and scheduler is None and device is None:   # all cached: the warm path
        jobs = check_options(seed=seed, quick=quick, n_jobs=n_jobs, scheduler=None,
                             integrator=integrator)
        memo_key = warm.memo_key(**inputs)
        memo = warm.read_memo(out / "cache", memo_key)
        if memo:
            with folder_lock(out, "--out"):  # a second study into this folder stops here
                found = warm.warm_stages(StageCache(out / "cache"), memo, reporter)
                if found:
                    entries, records = found
                    results = warm.warm_results(memo, records, n_jobs=jobs, scheduler=None)
                    _publish_outputs(out, entries, results, records, t_start, reporter)
                    return results
    cfg = make_config(preset, seed=seed, quick=quick, n_jobs=n_jobs, scheduler=scheduler,
                      viscoelasticity=viscoelasticity, trajectory=trajectory,
                      integrator=integrator, device=device)
    if cfg.scheduler is not None:
        check_scheduler(cfg.scheduler)
    runner = None
    with folder_lock(out, "--out"):          # a second study into this folder stops here
        try:
            if cfg.device is not None:       # connect now: a wrong device fails before stage 1
                from ..loop.device import DeviceRunner
                runner = DeviceRunner(cfg.device, cfg.params, key=key,
                                      report=lambda line: _note(reporter, line))
                runner.link()
            guard = contextlib.nullcontext()
            if runner is not None:
                from ..loop.engine import no_simulation
                guard = no_simulation(f"every run of this study is measured on {cfg.device}")
            with guard:
                entries, records = run_stages(cfg, out, reporter=reporter, only=only,
                                              runner=runner)
            device_info = None if runner is None else runner.describe()
        finally:
            if runner is not None:
                runner.close()
        from .results import build_results
        traj = cfg.target_trajectory()
        public_records = [{k: v for k, v in r.items() if k != "traceback"} for r in records]
        results = build_results(cfg, traj, entries, public_records,
                                time.perf_counter() - t_start, out=out, device=device_info)
        _publish_outputs(out, entries, results, records, t_start, reporter)
        if only is None and results["complete"] and runner is None:
            warm.write_memo(out / "cache", warm.memo_key(**inputs), public_records, results)
    return results


def _publish_outputs(out: Path, entries: dict, results: dict, records: list, t_start: float,
                     reporter) -> None:
    """Validate ``results`` (our own bug if it breaks its schema: nothing is published), write
    the failed stages' tracebacks, then publish the artefacts, ``report.html`` and, last,
    ``results.json`` (:func:`viscoarm.report.publication.publish_study`); fills in the total
    wall time."""
    from .html import render
    from .schema import SCHEMA, validate

    errors = validate(results, SCHEMA)
    if errors:      # our own bug: never write a results.json that breaks its schema
        raise ViscoarmError("results.json: expected a document valid against its schema, "
                            f"got {len(errors)} error(s), first: {errors[0]}")
    for r in records:                        # tracebacks of failed stages, for debugging
        if "traceback" in r:
            atomic_write_text(out / "cache" / "errors" / f"{r['id']}.txt", r["traceback"],
                              what="--out")

    def documents() -> dict:
        results["wall_time_s"] = results["timings"]["total_wall_s"] = \
            time.perf_counter() - t_start
        return {SCHEMA_FILE: _json_bytes(SCHEMA), REPORT: render(results, out).encode(),
                RESULTS: _json_bytes(results)}

    publish_study(out, entries, documents, lambda msg: _warn(reporter, msg))


def _json_bytes(obj) -> bytes:
    from ..fileio import jsonable
    return (json.dumps(obj, indent=2, default=jsonable) + "\n").encode()
