"""The stage cache: keys from the configuration, entries valid only when every file checks."""
from __future__ import annotations

import json
import os

import pytest

from viscoarm.report.cache import StageCache, publish, sha256_file
from viscoarm.report.config import make_config, stage_key


def test_keys_depend_on_settings_upstream_and_version(monkeypatch):
    a = stage_key("c_sweep", {"Cs": [1.0, 0.1]}, {"training": "x"})
    assert len(a) == 64 and a == stage_key("c_sweep", {"Cs": [1.0, 0.1]}, {"training": "x"})
    assert a != stage_key("c_sweep", {"Cs": [1.0, 0.01]}, {"training": "x"})
    assert a != stage_key("c_sweep", {"Cs": [1.0, 0.1]}, {"training": "y"})
    assert a != stage_key("feedforward", {"Cs": [1.0, 0.1]}, {"training": "x"})
    # key order does not matter, the package version does
    assert stage_key("s", {"a": 1, "b": 2}, {}) == stage_key("s", {"b": 2, "a": 1}, {})
    import viscoarm.report.config as C
    monkeypatch.setattr(C, "__version__", "99.0")
    b = stage_key("c_sweep", {"Cs": [1.0, 0.1]}, {"training": "x"})
    assert a != b
    # ... and so does the source code of the package (a development checkout)
    assert len(C.code_digest()) == 64
    monkeypatch.setattr(C, "code_digest", lambda: "0" * 64)
    assert b != stage_key("c_sweep", {"Cs": [1.0, 0.1]}, {"training": "x"})


def test_design_excludes_execution_settings():
    a = make_config("paper", seed=3, quick=True, n_jobs=1)
    b = make_config("paper", seed=3, quick=True, n_jobs=2, scheduler="tcp://x:1")
    assert a.design() == b.design()
    assert a.noise_seeds == (300,) and a.params.arm.n_modes == 0
    full = make_config("paper", seed=1)
    assert full.noise_seeds == (100, 101, 102) and full.n_modes == 1
    assert full.beyond_seeds == (100,) and len(full.Cs) == 7


@pytest.mark.parametrize("kw", [{"seed": -1}, {"seed": True}, {"seed": 1.0}, {"n_jobs": 0},
                                {"n_jobs": -3}, {"scheduler": " "}, {"integrator": "euler"}])
def test_make_config_rejects_bad_values(kw):
    from viscoarm.errors import ParameterError
    with pytest.raises(ParameterError):
        make_config("paper", **{"quick": True, **kw})


def test_integrator_option_sets_the_arm_and_the_keys():
    """--integrator ros2 sets equipment.integrator, shows in the design, changes the stage keys
    (through the parameters every stage's settings carry)."""
    from viscoarm.report.stages import STAGES
    a = make_config("paper", quick=True)
    b = make_config("paper", quick=True, integrator="ros2")
    assert a.params.equipment.integrator == "exp4" and b.params.equipment.integrator == "ros2"
    assert a.design()["integrator"] == "exp4" and b.design()["integrator"] == "ros2"
    assert make_config("paper", quick=True, integrator="exp4").design() == a.design()
    st = {s.id: s for s in STAGES}["c_sweep"]
    assert st.settings(a) != st.settings(b)
    from viscoarm.report.results import study_assumptions
    row = {r["name"]: r for r in study_assumptions(b)}["equipment.integrator"]
    assert row["value"] == "ros2" and row["source"] == "--integrator"
    row = {r["name"]: r for r in study_assumptions(a)}["equipment.integrator"]
    assert row["value"] == "exp4" and row["source"].startswith("viscoarm.params")


def _entry(cache, tmp):
    folder = cache.begin("s", "k" * 64)
    (folder / "runs").mkdir()
    (folder / "runs" / "a.csv").write_text("t,q\n0,1\n")
    (folder / "figures").mkdir()
    (folder / "figures" / "fig.png").write_bytes(b"\x89PNG")
    return cache.commit("s", "k" * 64, {"x": [1, 2]}, 0.5)


def test_commit_load_roundtrip(tmp_path):
    cache = StageCache(tmp_path / "cache")
    e = _entry(cache, tmp_path)
    assert e.artefacts == ["figures/fig.png", "runs/a.csv"]
    got, why = cache.load("s", "k" * 64)
    assert why == "cached" and got.data == {"x": [1, 2]} and got.compute_s == 0.5
    assert got.artefacts == e.artefacts
    assert cache.load("s", "j" * 64) == (None, "not cached")
    # both know every artefact's checksum: the one committed is the one checked
    truth = {r: sha256_file(e.folder / r) for r in e.artefacts}
    assert e.sha256 == truth and got.sha256 == truth


def test_publishing_reads_each_artefact_once_and_records_its_checksum(tmp_path, monkeypatch):
    """The study's publication takes the checksums the cache checked (or computed) in this
    process instead of reading every file again; the manifest holds the files' true ones."""
    import viscoarm.report.publication as P
    cache = StageCache(tmp_path / "cache")
    _entry(cache, tmp_path)
    got, _ = cache.load("s", "k" * 64)
    out = tmp_path / "out"
    out.mkdir()
    read = []
    real = P.sha256_file
    monkeypatch.setattr(P, "sha256_file", lambda p: read.append(str(p)) or real(p))
    P.publish_study(out, {"s": got}, lambda: {}, lambda msg: None)
    assert not [p for p in read if str(cache.root) in p]       # no source read again
    files = json.loads((out / P.MANIFEST).read_text())["files"]
    for rel in ("figures/fig.png", "runs/s/a.csv"):
        assert files[rel] == [real(out / rel)]
    # an entry that does not know them (made elsewhere): read, as before
    got.sha256.clear()
    P.publish_study(out, {"s": got}, lambda: {}, lambda msg: None)
    assert [p for p in read if str(cache.root) in p]
    assert json.loads((out / P.MANIFEST).read_text())["files"] == files


@pytest.mark.parametrize("damage", ["delete", "change", "truncate_entry", "other_key",
                                    "no_entry"])
def test_damaged_entries_are_not_used(tmp_path, damage):
    cache = StageCache(tmp_path / "cache")
    e = _entry(cache, tmp_path)
    entry = e.folder / "entry.json"
    if damage == "delete":
        (e.folder / "runs" / "a.csv").unlink()
    elif damage == "change":
        (e.folder / "runs" / "a.csv").write_text("t,q\n0,2\n")
    elif damage == "truncate_entry":
        entry.write_text(entry.read_text()[:40])
    elif damage == "other_key":
        info = json.loads(entry.read_text())
        info["key"] = "z" * 64
        entry.write_text(json.dumps(info))
    else:
        entry.unlink()
    got, why = cache.load("s", "k" * 64)
    assert got is None and why != "cached"


def test_begin_clears_a_half_written_folder(tmp_path):
    cache = StageCache(tmp_path / "cache")
    folder = cache.begin("s", "k" * 64)
    (folder / "stale.csv").write_text("x")
    folder = cache.begin("s", "k" * 64)
    assert list(folder.iterdir()) == []


def test_publish_links_or_copies_and_replaces(tmp_path):
    src = tmp_path / "src.csv"
    src.write_text("a")
    dst = tmp_path / "out" / "sub" / "dst.csv"
    publish(src, dst)
    assert dst.read_text() == "a" and sha256_file(dst) == sha256_file(src)
    publish(src, dst)                    # again: no temporary file left behind
    assert sorted(p.name for p in dst.parent.iterdir()) == ["dst.csv"]
    other = tmp_path / "other.csv"
    other.write_text("b")
    publish(other, dst)
    assert dst.read_text() == "b" and src.read_text() == "a"
    mask = os.umask(0)
    os.umask(mask)
    assert os.stat(dst).st_mode & 0o777 == 0o666 & ~mask      # not the temp file's 0600
