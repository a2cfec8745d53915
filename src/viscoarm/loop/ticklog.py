"""Crash-safe run logs: JSON Lines, metadata first, one line appended and flushed per tick.

Format (one JSON object per line, UTF-8, ``\\n``-terminated)::

    {"type": "header", "format": "viscoarm-ticklog", "version": 1, "meta": {...}}
    {"type": "tick", "k": 0, ...}             # one per controller tick, in order
    {"type": "fault", ...}                    # any number of events ("fault", "note", ...)
    {"type": "end", "status": "ok", ...}      # only if the run ended normally

Non-finite floats are written as ``NaN``/``Infinity`` (Python's ``json``; most JSON readers
accept them with an option).

Guarantees:

* The header is written to a temporary file in the same folder, fsynced and linked into place
  (:func:`viscoarm.fileio.create_new_file`): if the log exists, its first line is a complete
  header. An existing file is never replaced: a log path that is taken, or is a directory, a
  device, a FIFO or a socket, is refused with one line (the CLI picks a free numbered name for
  its default log and says so).
* Each record is one ``os.write`` of a complete line on an ``O_APPEND`` descriptor (no user-space
  buffer): once :meth:`TickLog.tick` returns, the line is in the kernel and survives the death of
  the process (``kill -9``). A kill can only lose the record being written at that moment.
* fsync policy (``fsync=``): ``"end"`` (default) fsyncs the header and the end record; ticks
  survive a process crash but not a power loss or kernel crash. ``"every"`` fsyncs every record
  (survives power loss; costs one disk flush per tick: measure it on your disk before using it at
  100 Hz). An integer N fsyncs every N ticks.
* :func:`read_ticklog` reads at most :data:`MAX_LOG_BYTES` (checked before reading) and loads a
  partial log: a torn last line (no newline, or not valid JSON) is
  ignored and reported; anything malformed before it is an :class:`InputFileError`.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputFileError, OutputError, ParameterError
from ..fileio import create_new_file, jsonable, read_input_bytes

FORMAT = "viscoarm-ticklog"
VERSION = 1
#: Largest tick log read [bytes] (assumed: a tick line is about 1 kB, so 1 GiB is about three
#: hours at 100 Hz).
MAX_LOG_BYTES = 1 << 30


def _line(obj) -> bytes:
    try:
        return (json.dumps(obj, separators=(",", ":"), default=jsonable) + "\n").encode()
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"tick log record: expected JSON-serialisable values, got {exc}")


class TickLog:
    """Append-only crash-safe log (see module docstring).

    Parameters
    ----------
    path : str or Path
        Log file (created; an existing file is refused, never replaced).
    meta : dict
        Run metadata, written first (parameters, seed, controller, trajectory, ...).
    fsync : {"end", "every"} or int
        fsync policy (module docstring).
    """

    def __init__(self, path, meta: dict | None = None, *, fsync="end"):
        if not (fsync in ("end", "every") or (isinstance(fsync, int) and not isinstance(fsync, bool)
                                              and fsync >= 1)):
            raise ParameterError(f"tick log fsync: expected 'end', 'every' or an integer >= 1, "
                                 f"got {fsync!r}")
        self.path = Path(path)
        self.fsync = fsync
        self.n_ticks = 0
        header = _line({"type": "header", "format": FORMAT, "version": VERSION, "meta": meta or {}})
        self._fd = create_new_file(self.path, header, what="tick log")

    @property
    def closed(self) -> bool:
        return self._fd is None

    def _write(self, data: bytes, sync: bool) -> None:
        if self._fd is None:
            raise ParameterError(f"tick log {self.path}: expected an open log, got a closed one")
        try:
            view = memoryview(data)
            while view:
                n = os.write(self._fd, view)
                view = view[n:]
            if sync:
                os.fsync(self._fd)
        except OSError as exc:         # disk full, I/O error: one line, the lines so far kept
            raise OutputError(f"tick log {self.path}: expected the record appended, got "
                              f"{exc.__class__.__name__}: {exc.strerror or exc} (the log holds "
                              f"every record before it)") from None

    def tick(self, record: dict) -> None:
        """Append one tick record (``"type": "tick"`` is added)."""
        self.n_ticks += 1
        sync = self.fsync == "every" or (isinstance(self.fsync, int)
                                         and self.n_ticks % self.fsync == 0)
        self._write(_line({"type": "tick", **record}), sync)

    def event(self, kind: str, record: dict) -> None:
        """Append an event record of type ``kind`` (e.g. ``"fault"``), fsynced."""
        self._write(_line({"type": kind, **record}), True)

    def close(self, status: str = "ok", **summary) -> None:
        """Append the end record (fsynced) and close; idempotent."""
        if self._fd is None:
            return
        try:
            end = {"type": "end", "status": status, "n_ticks": self.n_ticks, **summary}
            self._write(_line(end), True)
        finally:
            os.close(self._fd)
            self._fd = None

    def abandon(self) -> None:
        """Close without an end record (what a crash leaves; used by tests)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close("ok" if exc_type is None else f"error: {exc_type.__name__}")


@dataclass
class TickLogData:
    """A loaded tick log.

    Attributes
    ----------
    meta : dict
        The header's metadata.
    ticks : list of dict
        Tick records in file order.
    events : list of dict
        Non-tick records other than header and end (faults, notes), in order.
    end : dict or None
        The end record (None if the run did not end normally).
    torn : bool
        A torn last line was ignored.
    """

    meta: dict
    ticks: list
    events: list = field(default_factory=list)
    end: dict | None = None
    torn: bool = False

    @property
    def complete(self) -> bool:
        """True if the log has its end record."""
        return self.end is not None

    def column(self, name: str) -> np.ndarray:
        """One field across all ticks as an array (e.g. ``"q"`` -> (n, 2))."""
        missing = [i for i, t in enumerate(self.ticks) if name not in t]
        if missing:
            raise InputFileError(f"tick log: field {name!r}: expected in every tick, missing in "
                                 f"tick record {missing[0]}")
        return np.array([t[name] for t in self.ticks], dtype=float)

    @property
    def faults(self) -> list:
        """The fault events."""
        return [e for e in self.events if e.get("type") == "fault"]


def read_ticklog(path) -> TickLogData:
    """Load a tick log, complete or cut short by a crash (see module docstring).

    Raises
    ------
    InputFileError
        Missing/unreadable file, missing header, or a malformed line before the last.
    """
    path = Path(path)
    raw = read_input_bytes(path, what="tick log", kind="JSON Lines", max_bytes=MAX_LOG_BYTES)
    lines = raw.split(b"\n")
    torn = False
    if lines and lines[-1] == b"":
        lines.pop()
    elif lines:
        lines.pop()          # no final newline: the last record was being written
        torn = True
    records = []
    for i, line in enumerate(lines):
        try:
            rec = json.loads(line.decode("utf-8"))
            if not isinstance(rec, dict) or not isinstance(rec.get("type"), str):
                raise ValueError("not a record")
        except (ValueError, UnicodeDecodeError) as exc:
            if i == len(lines) - 1 and not torn:
                torn = True
                break
            raise InputFileError(f"tick log {path.name} line {i + 1}: expected a JSON record, got "
                                 f"{line[:60]!r} ({exc.__class__.__name__})")
        records.append(rec)
    if not records or records[0].get("type") != "header" or records[0].get("format") != FORMAT:
        raise InputFileError(f"tick log {path.name} line 1: expected a {FORMAT} header, got "
                             f"{(lines[0][:60] if lines else b'')!r}")
    if records[0].get("version") != VERSION:
        raise InputFileError(f"tick log {path.name}: expected version {VERSION}, got "
                             f"{records[0].get('version')!r}")
    data = TickLogData(meta=records[0].get("meta", {}), ticks=[], torn=torn)
    for rec in records[1:]:
        typ = rec["type"]
        if typ == "tick":
            data.ticks.append(rec)
        elif typ == "end":
            data.end = rec
        else:
            data.events.append(rec)
    return data
