"""A process of its own that draws the study's figures, so that drawing leaves this process.

Drawing a figure is pure Python (matplotlib's layout engines and text measurement) and holds
the interpreter lock. In the study that was about 9 s of CPU (measured: 7.4 s drawing and
encoding the PNGs, 1.6 s building the figures) on the writer thread, in the one process that
also runs the stages' own work: that process was the study's bottleneck (sampled: its lock
held nearly all the time, while the helper processes were idle at times). A
:class:`FigureProcess` takes figure jobs, draws them and sends back the PNG bytes; the writer
thread writes them, in order, as before (:meth:`StageContext.save_figure
<viscoarm.report.stages.StageContext.save_figure>`).

A job is a picklable function of no argument (a ``functools.partial`` of a module-level
function and its data) that returns a figure, sent back as PNG bytes
(:func:`viscoarm.report.figures.png_bytes`), or bytes (an animation,
:func:`viscoarm.loop.animation.animation_bytes`). The bytes are those the writer thread would
have written (the same functions in both; tested).
The bytes come back through a file of a private temporary folder (removed by
:meth:`FigureProcess.close`), the message that says so through a queue: every message is short
enough to be written to the pipe at once, so that a drawing process killed at any moment leaves
no half-sent message to wait for. When a job cannot be pickled (python-control's systems
cannot) or unpickled there, or the process dies before it finishes a job, the figure is drawn
in this process instead: a figure is never lost to the drawing process.

The process is forked (Linux only), while this process runs one thread (before the helpers
and the writer thread start), and ends when told to, on Ctrl-C, or with its parent (signalled
when forked from the main thread, else when it next waits for a job and sees it gone),
removing its temporary folder; only a drawing process killed with -9 together with its parent
leaves that folder behind.
"""
from __future__ import annotations

import os
import pickle
import queue as _queue

#: How often [s] the drawing process checks that its parent is alive while idle, and the
#: writer thread that the drawing process is alive while it waits for a figure.
POLL_S = 0.5


def _bytes(fn) -> bytes:
    """What job ``fn`` makes, as bytes (a figure as PNG)."""
    out = fn()
    if isinstance(out, bytes):
        return out
    from . import figures as F
    return F.png_bytes(out)


#: Largest pickled error sent back [bytes]: every message stays under the pipe's atomic write
#: size (POSIX PIPE_BUF, 4096 bytes), so a process killed while it sends leaves no half message.
MAX_MESSAGE = 3000


def _serve(jobs, results, folder: str, parent: int, tied: bool) -> None:
    """The drawing process: ``(job id, pickled function)`` from ``jobs``; the bytes of each
    job go to a file of ``folder`` (written whole, then renamed), and a short message to
    ``results``: ``(job id, "done", file name)``, ``(job id, "error", error)`` (the job's own
    error) or ``(job id, "here", None)`` (it could not be unpickled here: the study runs it
    itself). ``None`` ends it. ``tied``: forked from the main thread, so sent SIGTERM when its
    parent ends (:func:`~viscoarm.studies.parallel.die_with_parent`); else it ends when it
    sees its parent gone (within :data:`POLL_S` while idle); either way it removes ``folder``
    first."""
    import shutil
    import signal

    def orphaned(*_):                 # the study is gone (killed): so are we, and our files
        shutil.rmtree(folder, ignore_errors=True)
        os._exit(0)
    signal.signal(signal.SIGTERM, orphaned)
    if tied:
        from ..studies.parallel import die_with_parent
        die_with_parent(parent, signal.SIGTERM)
    try:
        from . import figures  # noqa: F401  (matplotlib, Agg, before the first job)
        while True:
            try:
                item = jobs.get(timeout=POLL_S)
            except _queue.Empty:
                if os.getppid() != parent:
                    orphaned()
                continue
            if item is None:
                return
            jid, blob = item
            try:
                fn = pickle.loads(blob)
            except Exception:                       # e.g. defined after the fork
                results.put((jid, "here", None))
                continue
            try:
                data = _bytes(fn)
            except Exception as exc:                # the figure's own error: the stage's
                results.put((jid, "error", _portable(exc)))
                continue
            name = f"{jid}.out"
            try:
                with open(os.path.join(folder, name + ".part"), "wb") as fh:
                    fh.write(data)
                os.replace(os.path.join(folder, name + ".part"), os.path.join(folder, name))
            except OSError:                         # e.g. the temporary folder is full:
                results.put((jid, "here", None))    # the study's writer makes it instead
                continue
            results.put((jid, "done", name))
    except KeyboardInterrupt:                       # Ctrl-C reaches the whole process group
        return


def _portable(exc: BaseException) -> BaseException:
    """``exc`` if it pickles in at most :data:`MAX_MESSAGE` bytes, else a RuntimeError that
    carries its type and (the start of) its message."""
    try:
        blob = pickle.dumps(exc)
        if len(blob) <= MAX_MESSAGE:
            pickle.loads(blob)
            return exc
    except Exception:
        pass
    return RuntimeError(f"{exc.__class__.__name__}: {str(exc)[:600]}")  # <= 2.4 kB in UTF-8


class FigureProcess:
    """One forked process that draws figures (:mod:`module docstring <viscoarm.report.drawing>`).

    :meth:`submit` is called on one thread (the stages' own), :meth:`output` on another (the
    writer thread), each job's :meth:`output` once, in the order of the submits."""

    def __init__(self):
        import multiprocessing
        import tempfile
        import threading
        ctx = multiprocessing.get_context("fork")
        self._folder = tempfile.mkdtemp(prefix="viscoarm-figures-")   # the bytes, by file
        self._jobs = ctx.Queue()          # put from the stage thread (a feeder thread sends)
        self._results = ctx.Queue()       # short messages only (MAX_MESSAGE)
        tied = threading.current_thread() is threading.main_thread()
        self._proc = ctx.Process(target=_serve,
                                 args=(self._jobs, self._results, self._folder, os.getpid(),
                                       tied),
                                 name="viscoarm-figures", daemon=True)
        self._proc.start()
        self._next = 0
        self._early = {}                  # messages that came before the one waited for

    def submit(self, fn):
        """Queue ``fn`` (no argument; returns a Figure or bytes) for drawing; returns the job's
        ticket, or None when ``fn`` cannot be pickled or the process is gone (draw it here
        then)."""
        if not self._proc.is_alive():
            return None
        try:
            blob = pickle.dumps(fn, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:
            return None
        jid = self._next
        self._next += 1
        self._jobs.put((jid, blob))
        return jid, fn

    def output(self, ticket) -> bytes:
        """The bytes of the submitted job ``ticket`` (a figure's PNG); the job's own error is
        raised here. If the drawing process died before it finished the job, or could not
        unpickle it, the job runs in this process."""
        jid, fn = ticket
        while jid not in self._early:
            try:
                got, kind, value = self._results.get(timeout=POLL_S)
            except _queue.Empty:
                if not self._proc.is_alive() and self._results.empty():
                    return _bytes(fn)         # it died: whole messages only, none left
                continue
            self._early[got] = (kind, value)
        kind, value = self._early.pop(jid)
        if kind == "error":
            raise value
        if kind == "here":
            return _bytes(fn)
        path = os.path.join(self._folder, value)
        with open(path, "rb") as fh:
            data = fh.read()
        os.unlink(path)
        return data

    def close(self) -> None:
        """Let the process finish the queued jobs and end; wait for it; remove its files."""
        import shutil
        if self._proc.is_alive():
            self._jobs.put(None)
            self._proc.join(timeout=30)
        if self._proc.is_alive():        # pragma: no cover - a figure that never ends
            self._proc.kill()
            self._proc.join()
        self._jobs.cancel_join_thread()  # jobs a dead process never took: not waited for
        self._jobs.close()
        self._results.close()
        shutil.rmtree(self._folder, ignore_errors=True)
