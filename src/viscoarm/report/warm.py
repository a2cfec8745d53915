"""The warm path of ``reproduce``: a study whose every stage is cached, published again without
building its configuration or its tables again.

After a complete study, :func:`~viscoarm.report.reproduce.reproduce` writes a *study memo*,
``DIR/cache/study-<key[:16]>.json``::

    {"format": "viscoarm-study-memo", "key": <64 hex>,
     "stages": [{"id", "number", "title", "key"}, ...],
     "results": {...results.json without what changes from call to call...}}

Its key (:func:`memo_key`) hashes what the user gave - the preset, seed, ``--quick``,
viscoelasticity entry, trajectory file and integrator as given, the output folder's absolute
path (results.json names the model files the study wrote there: a copied or moved folder takes
the full path), the SHA-256 of every named file that exists (shipped presets and entries are package files) - with the package version and the
digest of *every* source file of the package (:func:`~viscoarm.report.config.code_digest` with
nothing excluded: the memo holds the report's own tables). The same inputs with the same code
give the same configuration, the same stage keys and the same results.json, so a later call
that finds the memo checks every stage entry (:meth:`StageCache.load`, artefacts checksummed as
usual), publishes them and writes results.json and report.html with this call's stage records,
timings and execution settings, without importing the models, the learners, SciPy or the
plotting library. Anything else - no memo, a stage entry missing or changed, ``only`` or a
scheduler given - takes the full path (the tests compare the documents of the two paths).
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from types import SimpleNamespace

from .. import __version__
from ..fileio import is_existing_file

MEMO_FORMAT = "viscoarm-study-memo"
#: results.json fields that change from call to call; the memo holds everything else.
VOLATILE = ("created", "complete", "stages", "timings", "wall_time_s")
#: fields of results.json's "study" that are execution settings, not part of the numbers.
EXECUTION = ("n_jobs", "scheduler")


#: Largest named input file the memo key hashes [bytes] (larger ones get no memo: the full
#: path reads them under its own limits and says what is wrong).
MAX_HASHED_BYTES = 64 << 20


def _file_digest(given) -> str | None:
    """SHA-256 of the regular file ``given`` names (streamed), None if it names none; ``"large"``
    above :data:`MAX_HASHED_BYTES`."""
    if given is None or not is_existing_file(given):
        return None
    try:
        with open(given, "rb") as f:
            if os.fstat(f.fileno()).st_size > MAX_HASHED_BYTES:
                return "large"
            return hashlib.file_digest(f, "sha256").hexdigest()
    except OSError:
        return None


def memo_key(*, preset, seed, quick, viscoelasticity, trajectory, integrator, out=None) -> str:
    """Key of the study memo (module docstring): 64 hex digits; ``out``: the output folder."""
    from .config import REPORT_FORMAT_VERSION, canonical_json, code_digest
    inputs = {name: (None if v is None else str(v), _file_digest(v))
              for name, v in (("preset", preset), ("viscoelasticity", viscoelasticity),
                              ("trajectory", trajectory))}
    body = canonical_json({"memo": MEMO_FORMAT, "inputs": inputs, "seed": seed,
                           "quick": bool(quick), "integrator": integrator,
                           "out": None if out is None else str(Path(out).resolve()),
                           "version": __version__, "format": REPORT_FORMAT_VERSION,
                           "code": code_digest(())})
    return hashlib.sha256(body.encode()).hexdigest()


def memo_path(cache_root: Path, key: str) -> Path:
    return Path(cache_root) / f"study-{key[:16]}.json"


def write_memo(cache_root: Path, key: str, records: list, results: dict) -> None:
    """Store the memo of a complete study (``records``: its stage records)."""
    from ..fileio import atomic_write_json
    # the volatile fields stay as None, in place, so that results.json keeps its key order
    static = {k: (None if k in VOLATILE else v) for k, v in results.items()}
    static["study"] = {k: (None if k in EXECUTION else v) for k, v in static["study"].items()}
    atomic_write_json(memo_path(cache_root, key), {
        "format": MEMO_FORMAT, "key": key,
        "stages": [{f: r[f] for f in ("id", "number", "title", "key")} for r in records],
        "results": static})


def read_memo(cache_root: Path, key: str) -> dict | None:
    """The memo of ``key``, or None (missing, unreadable, another key or format)."""
    from ..errors import ViscoarmError
    from ..fileio import MAX_JSON_BYTES, read_input_bytes
    try:      # a FIFO, device node or huge file there is refused, not read (nor waited on)
        memo = json.loads(read_input_bytes(memo_path(cache_root, key), what="study memo",
                                           kind="JSON", max_bytes=MAX_JSON_BYTES))
    except (ViscoarmError, OSError, UnicodeDecodeError, ValueError):
        return None
    ok = (isinstance(memo, dict) and memo.get("format") == MEMO_FORMAT
          and memo.get("key") == key and isinstance(memo.get("stages"), list)
          and all(isinstance(st, dict) and all(isinstance(st.get(f), str)
                                               for f in ("id", "number", "title", "key"))
                  for st in memo["stages"])
          and isinstance(memo.get("results"), dict)
          and isinstance(memo["results"].get("study"), dict))
    return memo if ok else None


def warm_stages(cache, memo: dict, reporter) -> tuple[dict, list] | None:
    """Every stage's cache entry by the memo's keys and the stage records of this call, or
    None if one of them is not a valid entry (the full path then takes over). The stage table
    is the memo's (the same code wrote it: the key holds the code digest), so that the stage
    module and what it imports stay unloaded."""
    entries, records = {}, []
    for st in memo["stages"]:
        t0 = time.perf_counter()
        entry, _ = cache.load(st["id"], st["key"])
        if entry is None:
            return None
        entries[st["id"]] = entry
        records.append({"id": st["id"], "number": st["number"], "title": st["title"],
                        "status": "cached", "wall_s": time.perf_counter() - t0,
                        "compute_s": entry.compute_s, "key": st["key"], "error": None})
    for rec in records:                      # the same reports as the full path's
        stage = SimpleNamespace(id=rec["id"], number=rec["number"], title=rec["title"])
        reporter.stage_start(stage, 1)
        reporter.stage_progress(stage, 1)
        reporter.stage_end(stage, rec)
    return entries, records


def warm_results(memo: dict, records: list, *, n_jobs: int, scheduler) -> dict:
    """results.json of this call from the memo (before the timings are filled in)."""
    results = dict(memo["results"])
    results["study"] = {**results["study"], "n_jobs": n_jobs, "scheduler": scheduler}
    results["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    results["complete"] = True
    results["stages"] = records
    results["timings"] = {"stages": {r["id"]: r["wall_s"] for r in records},
                          "total_wall_s": 0.0}
    results["wall_time_s"] = 0.0
    return results
