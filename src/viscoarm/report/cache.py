"""Stage cache of the reproduce study: finished stages survive an interrupted study.

Layout: ``DIR/cache/<stage>-<key[:16]>/`` holds the stage's artefacts (runs as CSV + JSON,
datasets as CSV + JSON sidecar, SVR models as checksummed ``.npz`` model files, figures as PNG)
and ``entry.json``, written last, atomically::

    {"format": "viscoarm-stage-cache", "stage": ..., "key": <64 hex>, "version": ...,
     "data": {...the stage's tables...}, "compute_s": ..., "created": ...,
     "artefacts": [{"path": "runs/x.csv", "sha256": ...}, ...]}

An entry is used only if ``entry.json`` parses, names the same stage and key, and every artefact
it lists exists with the recorded SHA-256: a killed stage (no ``entry.json``), a deleted file or
a changed byte means the stage is computed again. Nothing on disk is a pickle: runs and datasets
are text, models go through :func:`viscoarm.learning.save_model` / ``load_model``.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..fileio import atomic_write_bytes, atomic_write_json

CACHE_FORMAT = "viscoarm-stage-cache"
ENTRY = "entry.json"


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
    """

    stage: str
    key: str
    folder: Path
    data: dict
    artefacts: list = field(default_factory=list)
    compute_s: float = 0.0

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
        """The valid entry of ``(stage, key)``, or ``(None, why)`` if there is none."""
        folder = self.folder(stage, key)
        entry_path = folder / ENTRY
        if not entry_path.is_file():
            return None, "not cached"
        try:
            info = json.loads(entry_path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            return None, f"unreadable {ENTRY} ({exc.__class__.__name__})"
        if not (isinstance(info, dict) and info.get("format") == CACHE_FORMAT
                and info.get("stage") == stage and info.get("key") == key
                and isinstance(info.get("data"), dict)
                and isinstance(info.get("artefacts"), list)):
            return None, f"{ENTRY} of another stage, key or format"
        rels = []
        for art in info["artefacts"]:
            if not (isinstance(art, dict) and isinstance(art.get("path"), str)
                    and isinstance(art.get("sha256"), str)):
                return None, f"malformed artefact record {art!r:.60}"
            p = folder / art["path"]
            if not p.is_file():
                return None, f"missing {art['path']}"
            if sha256_file(p) != art["sha256"]:
                return None, f"changed {art['path']} (checksum)"
            rels.append(art["path"])
        return CacheEntry(stage=stage, key=key, folder=folder, data=info["data"], artefacts=rels,
                          compute_s=float(info.get("compute_s", 0.0))), "cached"

    def begin(self, stage: str, key: str) -> Path:
        """Start writing ``(stage, key)``: an empty folder with no ``entry.json``."""
        folder = self.folder(stage, key)
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        return folder

    def commit(self, stage: str, key: str, data: dict, compute_s: float) -> CacheEntry:
        """Checksum every file written into the stage's folder and write ``entry.json`` last."""
        folder = self.folder(stage, key)
        rels = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")
                      if p.is_file() and p.name != ENTRY and not p.name.endswith(".tmp"))
        arts = [{"path": r, "sha256": sha256_file(folder / r)} for r in rels]
        atomic_write_json(folder / ENTRY, {
            "format": CACHE_FORMAT, "stage": stage, "key": key, "data": data,
            "artefacts": arts, "compute_s": compute_s,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
        return CacheEntry(stage=stage, key=key, folder=folder, data=data, artefacts=rels,
                          compute_s=compute_s)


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
    else a byte copy), replacing what was there."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    make_readable(src)
    try:
        if dst.exists() and os.path.samefile(src, dst):
            return                    # already published (rename onto a hard link is a no-op)
    except OSError:
        pass
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.tmp")
    if tmp.exists():
        tmp.unlink()
    try:
        os.link(src, tmp)
        os.replace(tmp, dst)
    except OSError:
        if tmp.exists():
            tmp.unlink()
        atomic_write_bytes(dst, Path(src).read_bytes())
        make_readable(dst)
