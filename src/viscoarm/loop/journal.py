"""Per-run persistence of runs measured on a device: an interrupted study resumes.

A study on a device cannot recompute a run the way a simulation can, and its stages take
minutes; the report's cache keeps finished *stages* only. A :class:`RunJournal` keeps every run
of a stage the moment it completes, numbered in the order the stage asks for them::

    FOLDER/run-00001.csv, run-00001.json     the run (Run.save: lossless, repr floats)
    FOLDER/run-00001.done.json               written last: fingerprint + SHA-256 of both files

A stage computed again asks for the same runs in the same order (its inputs are the cached
upstream stages and the journal's own replayed runs, so even choices made from measured numbers
come out the same): :meth:`RunJournal.run` returns the kept run instead of measuring it again,
as long as its fingerprint (label, seed, trajectory, controller, feedforward plan) is the one
asked for and its files match their checksums. The first run that is missing, damaged or of
another fingerprint is measured, and every kept run after it is discarded (a stage that asks for
something else from there on is another computation).

Every run a study gets from a device runner has gone through its journal file (stored, then
loaded), so an uninterrupted study and a resumed one compute with the same numbers.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import numpy as np

from ..fileio import atomic_write_json, is_existing_file, read_input_text
from .run import Run

JOURNAL_FORMAT = "viscoarm-run-journal"
JOURNAL_VERSION = 1


def _digest(a) -> str:
    return hashlib.sha256(np.ascontiguousarray(np.asarray(a, float)).tobytes()).hexdigest()


def fingerprint(controller, traj, *, seed, label=None) -> str:
    """What identifies a run of a study (hex SHA-256): its label and seed, the trajectory
    (name and angles), the controller's label and feedback gains and its feedforward's plan of
    the trajectory (voltages)."""
    body = {"label": label, "seed": seed, "trajectory": getattr(traj, "name", None),
            "q": _digest(traj.q), "controller": getattr(controller, "label", None)}
    fb = getattr(controller, "feedback", None)
    if fb is not None and hasattr(fb, "R"):
        body["feedback"] = [_digest(fb.R), _digest(fb.D)]
    ff = getattr(controller, "feedforward", None)
    if ff is not None and callable(getattr(ff, "plan", None)):
        body["plan"] = _digest(ff.plan(traj))
    text = json.dumps(body, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _sha(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class RunJournal:
    """The kept runs of one stage computation (module docstring).

    Parameters
    ----------
    folder : str or Path
        Created on the first run stored.

    Attributes
    ----------
    replayed, measured : int
        Runs returned from the journal / measured and stored since this object was made.
    """

    def __init__(self, folder):
        self.folder = Path(folder)
        self.index = 0
        self.replayed = 0
        self.measured = 0
        self._stale = False

    def _stem(self, i: int) -> Path:
        return self.folder / f"run-{i:05d}"

    def _load(self, i: int, fp: str) -> Run | None:
        stem = self._stem(i)
        done = stem.with_name(stem.name + ".done.json")
        if not is_existing_file(done):
            return None
        try:
            info = json.loads(read_input_text(done, what="run journal", kind="JSON",
                                              max_bytes=1 << 16))
            csv_path, json_path = Run.paths(stem)
            ok = (isinstance(info, dict) and info.get("format") == JOURNAL_FORMAT
                  and info.get("version") == JOURNAL_VERSION and info.get("fingerprint") == fp
                  and info.get("csv") == _sha(csv_path) and info.get("json") == _sha(json_path))
            return Run.load(stem) if ok else None
        except Exception:      # noqa: BLE001  (a damaged or unreadable record: measure again)
            return None

    def _discard_from(self, i: int) -> None:
        """Remove run ``i`` and every later one (they belong to another computation)."""
        if not self.folder.is_dir():
            return
        for p in self.folder.iterdir():
            try:
                n = int(p.name[4:9]) if p.name.startswith("run-") else 0
            except ValueError:
                continue
            if n >= i:
                try:
                    p.unlink()
                except OSError:
                    pass

    def run(self, fp: str, measure) -> Run:
        """The next run: kept if run number ``index + 1`` has fingerprint ``fp`` and intact
        files, else ``measure()`` stored and read back."""
        self.index += 1
        i = self.index
        if not self._stale:
            kept = self._load(i, fp)
            if kept is not None:
                self.replayed += 1
                return kept
            self._stale = True
            self._discard_from(i)
        run = measure()
        self.folder.mkdir(parents=True, exist_ok=True)
        stem = self._stem(i)
        csv_path, json_path = run.save(stem)
        atomic_write_json(stem.with_name(stem.name + ".done.json"),
                          {"format": JOURNAL_FORMAT, "version": JOURNAL_VERSION,
                           "fingerprint": fp, "csv": _sha(csv_path), "json": _sha(json_path)},
                          what="run journal")
        self.measured += 1
        return Run.load(stem)

    def remove(self) -> None:
        """Delete the journal (its stage is committed to the cache)."""
        if os.path.lexists(self.folder):
            shutil.rmtree(self.folder, ignore_errors=True)
