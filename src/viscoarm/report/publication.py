"""Publication of a study into its output folder: nothing lost, nothing half-written.

The study's files are listed, with their SHA-256, in ``DIR/.viscoarm-manifest.json``. A later
study replaces or removes a file only when it is absent, identical to what it would write, or
still as the manifest says a study wrote it; a name it needs that holds anything else (a file of
the user's, a file changed since, a symbolic link, a directory, a device) stops the publication
before anything is written (:func:`publish_study`). A stale file of an earlier study that was
changed since is kept (with a warning). A folder from before manifests is adopted from the
files its ``results.json`` lists (:func:`read_manifest`).

Order of :func:`publish_study`: refuse or go on; write the manifest of intent (the files of the
earlier and of this study); link every artefact from the cache; remove the stale files; write
the documents (results.schema.json, report.html, results.json last); write the final manifest.
Killed at any point, the manifest covers every file the folder may hold of ours.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from ..errors import OutputError, ViscoarmError
from ..fileio import MAX_JSON_BYTES, atomic_write_bytes, atomic_write_json, read_input_text
from .cache import make_readable, publish, safe_artefact_path, sha256_file

RESULTS = "results.json"
REPORT = "report.html"
SCHEMA_FILE = "results.schema.json"
MANIFEST = ".viscoarm-manifest.json"
MANIFEST_FORMAT = "viscoarm-manifest"
MANAGED = ("figures", "runs", "datasets", "models")
#: The documents of a study, in the order they are written (results.json last).
DOCS = (SCHEMA_FILE, REPORT, RESULTS)


def read_manifest(out: Path, warn) -> dict:
    """``{relative path: [sha256, ...]}`` of the files earlier studies published here (a folder
    without a manifest: the files its results.json lists, adopted with their present content)."""
    path = out / MANIFEST
    if os.path.lexists(path):
        try:
            info = json.loads(read_input_text(path, what="manifest", kind="JSON",
                                              max_bytes=MAX_JSON_BYTES))
            files = info["files"] if info.get("format") == MANIFEST_FORMAT else None
            if isinstance(files, dict) and all(
                    isinstance(k, str) and isinstance(v, list)
                    and all(isinstance(x, str) for x in v) for k, v in files.items()):
                return files
        except (ViscoarmError, ValueError, KeyError, TypeError, AttributeError, RecursionError):
            pass
        warn(f"{path}: unreadable manifest; the files it listed are treated as "
                        f"yours (kept, never replaced)")
        return {}
    return _legacy_manifest(out)


def _legacy_manifest(out: Path) -> dict:
    res_path = out / RESULTS
    try:
        res = json.loads(read_input_text(res_path, what="results", kind="JSON",
                                         max_bytes=MAX_JSON_BYTES))
    except (ViscoarmError, ValueError, RecursionError):
        return {}
    if not isinstance(res, dict) or res.get("format") != "viscoarm-results":
        return {}
    rels = [RESULTS, REPORT, SCHEMA_FILE]
    try:
        rels += [f["file"] for f in res.get("figures", [])]
        rels += [r["file"] + ext for r in res.get("runs", []) for ext in (".csv", ".json")]
        for d in res.get("datasets", []):
            rels += [d["file"], d["file"].rsplit(".", 1)[0] + ".json"]
        rels += [m["file"] for m in (res.get("feedforward") or {}).get("models", [])]
    except (TypeError, KeyError, AttributeError):
        return {}
    files = {}
    for rel in rels:
        p = out / rel
        if isinstance(rel, str) and (rel in (RESULTS, REPORT, SCHEMA_FILE)
                                     or safe_published_path(rel)) and p.is_file():
            files[rel] = [sha256_file(p)]
    return files


def safe_published_path(rel: str) -> bool:
    """A path the study may publish: under :data:`MANAGED` (a run's stage folder included)."""
    return safe_artefact_path(rel) is not None


def _plan(out: Path, entries: dict) -> tuple[dict, dict]:
    """``{relative destination: source path}`` of every artefact of the study, and the
    destinations' SHA-256 where the entries know it (checked or computed by the cache in this
    process: ``CacheEntry.sha256``)."""
    plan, digests = {}, {}
    for sid, e in entries.items():
        for rel in e.artefacts:
            top, rest = rel.split("/", 1)
            dst = f"runs/{sid}/{rest}" if top == "runs" else rel
            plan[dst] = e.path(rel)
            if rel in e.sha256:
                digests[dst] = e.sha256[rel]
    return plan, digests


def _ours(out: Path, rel: str, old: dict, src=None) -> bool:
    """True if the file at ``out/rel`` may be replaced: absent, written by an earlier study
    (its content is one the manifest recorded), or already the same content as ``src``."""
    p = out / rel
    if not os.path.lexists(p):
        return True
    if os.path.islink(p) or not p.is_file():
        return False
    if src is not None:
        try:
            if os.path.samefile(src, p):
                return True
        except OSError:
            pass
    digest = sha256_file(p)
    return digest in old.get(rel, ()) or (src is not None and digest == sha256_file(src))


def publish_study(out: Path, entries: dict, make_docs, warn) -> None:
    """Publish the study into ``out`` (module docstring): refuse before anything is written if a
    name we need holds a file we did not write; record the intent in the manifest; link every
    artefact; remove the stale files of earlier studies that are still as they wrote them; write
    the documents ``make_docs()`` returns (``{name: bytes}`` in order, results.json last, built
    once the artefacts are in place); write the final manifest."""
    old = read_manifest(out, warn)
    plan, known = _plan(out, entries)
    foreign = [rel for rel, src in plan.items() if not _ours(out, rel, old, src)]
    foreign += [name for name in DOCS if not _ours(out, name, old)]
    if foreign:
        raise OutputError(f"--out {out}: expected names this study may write (free, or files an "
                          f"earlier study wrote there), got {len(foreign)} file(s) it did not "
                          f"write, first {foreign[0]!r}; move them or choose another folder "
                          f"(nothing was published)")
    new = {rel: [known.get(rel) or sha256_file(src)] for rel, src in plan.items()}
    intent = {rel: sorted(set(old.get(rel, [])) | set(new.get(rel, [])))
              for rel in set(old) | set(new)}
    atomic_write_json(out / MANIFEST, {"format": MANIFEST_FORMAT, "version": 1, "files": intent},
                      what="--out")
    for rel, src in plan.items():
        publish(src, out / rel)
    for rel in sorted(set(old) - set(new) - set(DOCS)):
        p = out / rel
        if not (safe_published_path(rel) and os.path.lexists(p)):
            continue
        if _ours(out, rel, old):
            try:
                p.unlink()
            except OSError as exc:
                raise OutputError(f"--out: expected to remove the stale {str(p)!r}, got "
                                  f"{exc.__class__.__name__}: {exc.strerror or exc}") from None
            _prune_empty(p.parent, out)
        else:
            warn(f"kept {p}: an earlier study wrote it, it was changed since")
    for name, data in make_docs().items():          # results.json is last
        atomic_write_bytes(out / name, data, what="--out")
        make_readable(out / name)
        new[name] = [hashlib.sha256(data).hexdigest()]
    atomic_write_json(out / MANIFEST, {"format": MANIFEST_FORMAT, "version": 1, "files": new},
                      what="--out")
    make_readable(out / MANIFEST)


def _prune_empty(folder: Path, out: Path) -> None:
    """Remove ``folder`` and its parents up to (not including) the managed roots, while empty."""
    roots = {out / m for m in MANAGED}
    while folder not in roots and out in folder.parents:
        try:
            folder.rmdir()
        except OSError:
            return
        folder = folder.parent
