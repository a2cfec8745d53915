"""Stage cache of the reproduce study: finished stages survive an interrupted study.

Layout: ``DIR/cache/<stage>-<key[:16]>/`` holds the stage's artefacts (runs as CSV + JSON,
datasets as CSV + JSON sidecar, SVR models as checksummed ``.npz`` model files, figures as PNG)
and ``entry.json``, written last, atomically::

    {"format": "viscoarm-stage-cache", "version": 2, "stage": ..., "key": <64 hex>,
     "data": {...the stage's tables...}, "compute_s": ..., "created": ...,
     "artefacts": [{"path": "runs/x.csv", "sha256": ...}, ...],
     "digest": <64 hex>}

Content-addressed end to end: ``key`` addresses the entry by what decides its numbers (the
stage's settings, its upstream keys, the code; :func:`viscoarm.report.config.stage_key`), and
``digest`` is the SHA-256 of the canonical JSON of everything else in ``entry.json`` (its data,
its artefact list with their SHA-256, its timing), so every byte the study takes from an entry is
covered by a hash. An entry is used only if ``entry.json`` is a regular file of at most
:data:`MAX_ENTRY_BYTES`, parses, names the same stage, key, format and version, has the recorded
digest, and every artefact it lists is a regular file inside the entry's folder with the recorded
SHA-256: a killed stage (no ``entry.json``), a deleted file, a changed byte anywhere, an edited
number in ``data`` or a malformed record means the stage is computed again (with a one-line
warning saying why, :meth:`StageCache.load`). Nothing on disk is a pickle: runs and datasets are
text, models go through :func:`viscoarm.learning.save_model` / ``load_model``.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from ..errors import OutputError, ViscoarmError
from ..fileio import (atomic_write_bytes, atomic_write_json, check_output_path, is_existing_file,
                      read_input_text)

CACHE_FORMAT = "viscoarm-stage-cache"
#: Version of the entry layout (2: with ``digest``; entries of version 1 are recomputed).
CACHE_VERSION = 2
ENTRY = "entry.json"
#: Largest ``entry.json`` read [bytes] (the full study's largest is about 100 kB).
MAX_ENTRY_BYTES = 64 << 20
#: Top-level folders an artefact may live in (what :func:`viscoarm.report.reproduce` publishes).
ARTEFACT_FOLDERS = ("runs", "figures", "datasets", "models")


def entry_digest(info: dict) -> str:
    """SHA-256 (hex) of the canonical JSON of an entry record without its ``digest``."""
    body = {k: v for k, v in info.items() if k != "digest"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def safe_artefact_path(rel) -> str | None:
    """``rel`` if it is a plain relative POSIX path under one of :data:`ARTEFACT_FOLDERS` (no
    absolute path, no ``..``, no empty or hidden part), else None: an artefact record can never
    name a file outside its entry, nor make the publication write outside the output folder."""
    if not isinstance(rel, str) or not rel or "\\" in rel or "\0" in rel:
        return None
    p = PurePosixPath(rel)
    parts = p.parts
    if p.is_absolute() or len(parts) < 2 or parts[0] not in ARTEFACT_FOLDERS \
            or any(x in ("", ".", "..") or x.startswith(".") for x in parts) \
            or p.as_posix() != rel:
        return None
    return rel


def sha256_file(path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass
class CacheEntry:
    """A stage's stored result.

    Attributes
    ----------
    stage : str
    key : str
        64 hex digits (see :func:`viscoarm.report.config.stage_key`).
    folder : Path
        The entry's folder (artefact paths are relative to it).
    data : dict
        The stage's JSON-serialisable result (tables, figure records, artefact names).
    artefacts : list of str
        Relative paths of the files of the entry.
    compute_s : float
        Wall time the stage took when it was computed [s].
    sha256 : dict
        Artefact -> hex SHA-256 of its bytes, as checked by :meth:`StageCache.load` or
        computed by :meth:`StageCache.commit` (so that publishing the study does not read
        every file again: 60 ms of a 0.55 s warm study, measured); empty if unknown.
    """

    stage: str
    key: str
    folder: Path
    data: dict
    artefacts: list = field(default_factory=list)
    compute_s: float = 0.0
    sha256: dict = field(default_factory=dict)

    def path(self, rel: str) -> Path:
        """Absolute path of artefact ``rel``."""
        return self.folder / rel


class StageCache:
    """Stage results under ``root`` (``DIR/cache``), keyed by configuration hash."""

    def __init__(self, root):
        self.root = Path(root)

    def folder(self, stage: str, key: str) -> Path:
        """The folder of ``stage`` with ``key``."""
        return self.root / f"{stage}-{key[:16]}"

    def load(self, stage: str, key: str) -> tuple[CacheEntry | None, str]:
        """The valid entry of ``(stage, key)``, or ``(None, why)`` if there is none.

        ``why`` is ``"not cached"`` when there is no ``entry.json`` (nothing to warn about) and
        otherwise one line saying what is wrong with the entry (tampered, truncated, malformed);
        never an exception for what is on disk."""
        folder = self.folder(stage, key)
        entry_path = folder / ENTRY
        if not os.path.lexists(entry_path):
            return None, "not cached"
        try:
            info = json.loads(read_input_text(entry_path, what=ENTRY, kind="JSON",
                                              max_bytes=MAX_ENTRY_BYTES))
        except (ViscoarmError, ValueError, RecursionError) as exc:
            return None, f"unreadable {ENTRY} ({exc.__class__.__name__}: {str(exc)[:120]})"
        if not (isinstance(info, dict) and info.get("format") == CACHE_FORMAT
                and info.get("version") == CACHE_VERSION
                and info.get("stage") == stage and info.get("key") == key):
            return None, f"{ENTRY} of another stage, key, format or version"
        if not (isinstance(info.get("data"), dict) and isinstance(info.get("artefacts"), list)
                and isinstance(info.get("digest"), str)):
            return None, f"malformed {ENTRY} (data, artefacts or digest missing or mistyped)"
        try:
            digest = entry_digest(info)
        except (TypeError, ValueError) as exc:       # e.g. NaN written by hand
            return None, f"malformed {ENTRY} ({exc.__class__.__name__})"
        if digest != info["digest"]:
            return None, f"changed {ENTRY} (its content does not match its digest)"
        compute_s = info.get("compute_s", 0.0)
        if isinstance(compute_s, bool) or not isinstance(compute_s, (int, float)) \
                or not math.isfinite(compute_s) or compute_s < 0:
            return None, f"malformed {ENTRY} (compute_s {compute_s!r:.40})"
        rels, digests = [], {}
        for art in info["artefacts"]:
            if not (isinstance(art, dict) and safe_artefact_path(art.get("path"))
                    and isinstance(art.get("sha256"), str)):
                return None, f"malformed artefact record {art!r:.60}"
            p = folder / art["path"]
            if not is_existing_file(p) or os.path.islink(p):
                return None, f"missing {art['path']}"
            try:
                same = sha256_file(p) == art["sha256"]
            except OSError as exc:
                return None, f"unreadable {art['path']} ({exc.__class__.__name__})"
            if not same:
                return None, f"changed {art['path']} (checksum)"
            rels.append(art["path"])
            digests[art["path"]] = art["sha256"]
        return CacheEntry(stage=stage, key=key, folder=folder, data=info["data"], artefacts=rels,
                          compute_s=float(compute_s), sha256=digests), "cached"

    def begin(self, stage: str, key: str) -> Path:
        """Start writing ``(stage, key)``: an empty folder with no ``entry.json``."""
        folder = self.folder(stage, key)
        try:
            if os.path.islink(folder):
                os.unlink(folder)
            elif folder.exists():
                shutil.rmtree(folder)
            folder.mkdir(parents=True)
        except OSError as exc:
            raise OutputError(f"stage cache {folder}: expected a writable folder, got "
                              f"{exc.__class__.__name__}: {exc.strerror or exc}") from None
        return folder

    def commit(self, stage: str, key: str, data: dict, compute_s: float) -> CacheEntry:
        """Checksum every file written into the stage's folder and write ``entry.json`` last."""
        folder = self.folder(stage, key)
        rels = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")
                      if p.is_file() and p.name != ENTRY and not p.name.endswith(".tmp"))
        arts = [{"path": r, "sha256": sha256_file(folder / r)} for r in rels]
        info = {"format": CACHE_FORMAT, "version": CACHE_VERSION, "stage": stage, "key": key,
                "data": data, "artefacts": arts, "compute_s": float(compute_s),
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        info["digest"] = entry_digest(info)
        atomic_write_json(folder / ENTRY, info, what="stage cache")
        return CacheEntry(stage=stage, key=key, folder=folder, data=data, artefacts=rels,
                          compute_s=compute_s, sha256={a["path"]: a["sha256"] for a in arts})


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def make_readable(path) -> None:
    """Give an output file the usual permissions (``0o666 & ~umask``); the atomic writers'
    temporary files are created private (0600)."""
    try:
        os.chmod(path, 0o666 & ~_umask())
    except OSError:
        pass


def publish(src: Path, dst: Path) -> None:
    """Put a copy of ``src`` at ``dst`` atomically (a hard link when the file system allows,
    else a byte copy), replacing the regular file that was there (a directory, device node, FIFO
    or socket at ``dst`` is refused: :func:`viscoarm.fileio.check_output_path`)."""
    dst = check_output_path(dst, "--out")
    try:
        dst.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"--out: expected a writable folder for {str(dst)!r}, got "
                          f"{exc.__class__.__name__}: {exc.strerror or exc}") from None
    make_readable(src)
    try:
        if dst.exists() and os.path.samefile(src, dst):
            return                    # already published (rename onto a hard link is a no-op)
    except OSError:
        pass
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.tmp")
    try:
        if os.path.lexists(tmp):
            tmp.unlink()
        os.link(src, tmp)
        os.replace(tmp, dst)
    except OSError:
        try:
            if os.path.lexists(tmp):
                tmp.unlink()
        except OSError:
            pass
        atomic_write_bytes(dst, Path(src).read_bytes(), what="--out")
        make_readable(dst)
