"""The quick reproduce study end to end: outputs, schema, report, cache/resume, determinism.

Every test here runs (part of) the study: marked ``reproduce``. The cold quick study runs once
per session (conftest ``quick_study``); the determinism test runs a second one.
"""
from __future__ import annotations

import base64
import dataclasses
import html
import json
import re
import sys
import time

import numpy as np
import pytest

from viscoarm.report import reproduce, run_stages
from viscoarm.report.config import make_config
from viscoarm.report.schema import SCHEMA, validate
from viscoarm.report.stages import STAGE_IDS

pytestmark = pytest.mark.reproduce

PAPER_FIGURES = (6, 7, 8, 10, 11, 12, 13, 14)


def tables(res: dict) -> dict:
    """Every number of the study's tables (no timings, no costs, no dates)."""
    b = res["beyond"]
    return {
        "table3": res["table3"], "table4": res["table4"], "chosen_C": res["chosen_C"],
        "c_sweep": res["c_sweep"]["rows"], "feedforward": res["feedforward"]["rows"],
        "training": res["training"]["rows"], "hand": res["hand_path"]["rows"],
        "k_sweep": res["operator"]["k_sweep"], "ablation": res["operator"]["ablation"],
        "viscoelasticity": res["viscoelasticity"],
        "generalisation": b["generalisation"]["rows"],
        "autotune": [{k: v for k, v in r.items() if k != "cost_s"} for r in b["autotune"]["rows"]],
        "refinement": b["refinement"]["rows"],
        "heldout": b["generalisation"]["heldout"]["rows"],
        "best_tracking": {k: b["best_tracking"][k] for k in ("best", "rmse", "rmse_test",
                                                               "floor", "model_stem")},
        "comparisons": {k: v for k, v in res["comparisons"].items() if k != "autotune"},
    }


def test_quick_study_is_complete(quick_study):
    out, res, wall = quick_study
    assert res["complete"] is True
    assert [s["id"] for s in res["stages"]] == list(STAGE_IDS)
    assert all(s["status"] == "computed" for s in res["stages"])
    assert 0 < res["wall_time_s"] <= wall
    assert res["study"]["quick"] is True and res["study"]["n_modes"] == 0
    assert res["params"]["arm"]["n_modes"] == 0


def test_results_json_matches_schema_and_public_layout(quick_study):
    out, res, _ = quick_study
    assert validate(res) == []
    assert json.loads((out / "results.schema.json").read_text()) == SCHEMA
    # the public interface: table3 / table4 names and shapes, RMSE in rad
    assert [r["C"] for r in res["table3"]] == [100.0, 1.0, 0.1, 0.01]
    for r in res["table3"]:
        assert set(r) == {"C", "rmse"} and len(r["rmse"]) == 2
        assert all(1e-4 < x < 0.1 for x in r["rmse"])           # rad, not mrad
    assert [r["feedforward"] for r in res["table4"]] == ["none", "mechanical", "svr"]
    for r in res["table4"]:
        assert set(r) == {"feedforward", "rmse"} and all(1e-4 < x < 0.1 for x in r["rmse"])
    # Table 4's SVR row is the C-sweep's row at the chosen C (same controller, same seeds)
    c = res["chosen_C"]
    if c[0] == c[1]:
        row = next(r for r in res["table3"] if r["C"] == c[0])
        assert row["rmse"] == res["table4"][2]["rmse"]
    # assumptions: every assumed parameter and the module constants, each with a reason
    names = {a["name"] for a in res["assumptions"]}
    for n in ("equipment.servo_gain", "equipment.deadzone_right", "equipment.encoder_noise",
              "arm.m_e", "control.k", "svr.epsilon", "training.fc_link2", "control.fc_velocity",
              "control.fc_diff", "trajectory.q_start", "viscoelasticity.scaling"):
        assert n in names
    assert all(a["why"].strip() for a in res["assumptions"])
    assert res["timings"]["total_wall_s"] == res["wall_time_s"]
    assert set(res["timings"]["stages"]) == set(STAGE_IDS)


def test_every_output_file_exists(quick_study):
    out, res, _ = quick_study
    for f in res["figures"]:
        magic = b"GIF89a" if f["file"].endswith(".gif") else b"\x89PNG\r\n\x1a\n"
        assert (out / f["file"]).read_bytes()[:len(magic)] == magic
    assert any(f["file"] == "figures/anim_fig13.gif" for f in res["figures"])
    nums = {f["paper_figure"] for f in res["figures"]}
    assert set(PAPER_FIGURES) <= nums
    assert len(res["runs"]) > 20
    for r in res["runs"]:
        assert (out / (r["file"] + ".csv")).is_file() and (out / (r["file"] + ".json")).is_file()
    for d in res["datasets"]:
        assert (out / d["file"]).is_file()
    assert (out / "models" / "svr_feedforward.npz").is_file()
    assert not list(out.rglob("*.tmp"))


def test_saved_runs_and_models_reload(quick_study):
    from viscoarm.loop.run import Run
    from viscoarm.learning import load_model
    out, res, _ = quick_study
    rec = next(r for r in res["runs"] if r["stage"] == "feedforward" and r["name"] == "ff_svr")
    run = Run.load(out / rec["file"])
    np.testing.assert_allclose(run.rmse(), rec["rmse"], rtol=1e-12)
    model = load_model(out / "models" / "svr_feedforward.npz")
    assert list(model.C_) == res["chosen_C"]


def test_report_has_every_table_and_figure_embedded(quick_study):
    out, res, _ = quick_study
    page = (out / "report.html").read_text()
    for tid in ("table3", "table4", "table-k-sweep", "table-ablation", "table-generalisation",
                "table-autotune", "table-refinement", "assumptions", "parameters", "timings",
                "table-viscoelasticity", "table-training", "table-hand", "table-heldout",
                "table-best-tracking", "table-linear"):
        assert f'id="{tid}"' in page, tid
    for f in res["figures"]:
        m = re.search(rf'<figure id="fig-{re.escape(f["id"])}"><img alt="[^"]*" '
                      r'src="data:image/(?:png|gif);base64,([A-Za-z0-9+/=]+)"><figcaption>'
                      r'([^<]*)', page)
        assert m, f["id"]
        assert base64.b64decode(m.group(1)) == (out / f["file"]).read_bytes()
        if f["paper_figure"]:
            assert m.group(2).startswith(f"Figure {f['paper_figure']}:")
    # self-contained: no external resource, no script
    srcs = re.findall(r'(?:src|href)="([^"#][^"]*)"', page)
    assert srcs and all(s.startswith(("data:image/png;base64,", "data:image/gif;base64,"))
                        for s in srcs)
    assert "<script" not in page and "http://" not in page and "https://" not in page
    # the paper's published values beside ours, typos flagged, findings in words
    assert "0.206 (sic)" in page and "0.0174 (sic)" in page
    for c in res["comparisons"]["table3"] + res["comparisons"]["table4"]:
        assert html.escape(c["text"]) in page
    for a in res["assumptions"]:
        assert f"<code>{a['name']}</code>" in page


def test_rerun_reuses_every_stage(quick_study, study_copy):
    _, cold, cold_wall = quick_study
    out, _ = study_copy
    t0 = time.perf_counter()
    warm = reproduce(out, quick=True)
    wall = time.perf_counter() - t0
    assert all(s["status"] == "cached" for s in warm["stages"])
    assert tables(warm) == tables(cold)
    assert wall < 0.5 * cold_wall, (wall, cold_wall)
    assert json.loads((out / "results.json").read_text())["stages"] == warm["stages"]


def test_changed_deleted_or_truncated_cache_files_are_recomputed(quick_study, study_copy):
    _, cold, _ = quick_study
    out, _ = study_copy
    cache = out / "cache"
    # one byte changed in a run of the C-sweep
    (csv,) = [p for p in cache.glob("c_sweep-*/runs/svr_C1.csv")]
    data = bytearray(csv.read_bytes())
    data[200] = ord("7") if data[200] != ord("7") else ord("8")
    csv.write_bytes(bytes(data))
    # the operator stage's entry deleted, the hand-path entry truncated
    (entry,) = cache.glob("operator-*/entry.json")
    entry.unlink()
    (hand,) = cache.glob("hand_path-*/entry.json")
    hand.write_text(hand.read_text()[:100])
    from viscoarm.report.reproduce import StudyWarning
    with pytest.warns(StudyWarning) as warned:
        res = reproduce(out, quick=True)
    said = [str(w.message) for w in warned]
    assert any(m.startswith("cache entry c_sweep-") and "changed runs/svr_C1.csv" in m
               for m in said), said
    assert any(m.startswith("cache entry hand_path-") and "unreadable entry.json" in m
               for m in said), said
    assert not any("operator" in m for m in said)          # a missing entry is no warning
    status = {s["id"]: s["status"] for s in res["stages"]}
    assert status.pop("c_sweep") == "computed"
    assert status.pop("operator") == "computed"
    assert status.pop("hand_path") == "computed"
    assert set(status.values()) == {"cached"}
    assert tables(res) == tables(cold)


def test_interrupted_stage_leaves_no_entry_and_is_redone(study_copy, monkeypatch):
    import viscoarm.report.stages as S
    out, cold = study_copy
    (entry,) = (out / "cache").glob("refinement-*/entry.json")
    entry.unlink()
    real = S._refinement

    def killed(ctx):
        real(ctx)                       # writes its runs and figure ...
        raise KeyboardInterrupt         # ... and is killed before the entry is committed

    stages = tuple(dataclasses.replace(s, compute=killed) if s.id == "refinement" else s
                   for s in S.STAGES)
    monkeypatch.setattr(S, "STAGES", stages)
    (out / "results.json").unlink()
    (out / "report.html").unlink()
    with pytest.raises(KeyboardInterrupt):
        reproduce(out, quick=True)
    assert not list((out / "cache").glob("refinement-*/entry.json"))
    assert not (out / "results.json").exists() and not (out / "report.html").exists()
    monkeypatch.undo()
    res = reproduce(out, quick=True)
    assert {s["id"]: s["status"] for s in res["stages"]}["refinement"] == "computed"
    assert res["beyond"]["refinement"] == cold["beyond"]["refinement"]


def test_failing_stage_is_reported_and_dependants_skipped(study_copy, monkeypatch):
    import viscoarm.report.stages as S
    from viscoarm.cli.main import main
    out, _ = study_copy
    for p in (out / "cache").glob("c_sweep-*/entry.json"):
        p.unlink()

    def broken(ctx):
        raise RuntimeError("c_sweep: broken on purpose")

    stages = tuple(dataclasses.replace(s, compute=broken) if s.id == "c_sweep" else s
                   for s in S.STAGES)
    monkeypatch.setattr(S, "STAGES", stages)
    code = main(["reproduce", "--quick", "--out", str(out)])
    assert code == 1
    res = json.loads((out / "results.json").read_text())
    assert validate(res) == []
    st = {s["id"]: s for s in res["stages"]}
    assert res["complete"] is False
    assert st["c_sweep"]["status"] == "failed" and st["training"]["status"] == "cached"
    assert "RuntimeError" in st["c_sweep"]["error"]
    for dep in ("feedforward", "hand_path", "autotune", "refinement"):
        assert st[dep]["status"] == "skipped"
    assert st["operator"]["status"] == "cached" and res["table3"] == []
    page = (out / "report.html").read_text()
    assert "Incomplete" in page and "c_sweep failed" in page


def test_same_seed_same_numbers_other_seed_other_numbers(quick_study, tmp_path, monkeypatch):
    import importlib
    module = importlib.import_module("viscoarm.report.reproduce")
    _, cold, _ = quick_study
    order = []

    def latest_ready(todo, records, pending):
        """Another order than the study's: always the last stage whose needs have run."""
        ready = [st for st in todo if all(n in records for n in st.needs)]
        order.append(ready[-1].id)
        return ready[-1]
    monkeypatch.setattr(module, "next_stage", latest_ready)
    again = reproduce(tmp_path / "again", quick=True)        # a cold run of its own
    assert order[:2] == ["linear_analysis", "generalisation"] and sorted(order) == sorted(STAGE_IDS)
    assert [s["id"] for s in again["stages"]] == list(STAGE_IDS)    # recorded in study order
    assert all(s["status"] == "computed" for s in again["stages"])
    assert tables(again) == tables(cold)                # the order changes no number
    monkeypatch.undo()                                  # the seed-1 study in the study's order
    # another seed: other noise, other numbers (training data and C-sweep only, to keep it short)
    cfg = make_config("paper", seed=1, quick=True)
    entries, _ = run_stages(cfg, tmp_path / "seed1", only=["c_sweep"])
    rows = entries["c_sweep"].data["rows"]
    assert [r["C"] for r in rows] == [r["C"] for r in cold["c_sweep"]["rows"]]
    assert all(r["rmse"] != c["rmse"] for r, c in zip(rows, cold["c_sweep"]["rows"]))
    assert entries["training"].data["rows"][0]["seed"] == 100


def test_heldout_benchmark_and_the_gate_figure(quick_study):
    from viscoarm.studies.generalisation import DEFAULT_LEARNER, LEARNERS
    out, res, _ = quick_study
    h = res["beyond"]["generalisation"]["heldout"]
    assert [s["learner"] for s in h["summary"]] == [n for n, *_ in LEARNERS]
    assert h["default_learner"] == DEFAULT_LEARNER and len(h["cases"]) == 10   # quick: 1/3
    for s in h["summary"] + h["summary_raw"]:
        assert 0 <= s["beats_mechanical"] <= 1 and s["worst_ratio_mechanical"] > 0
    ids = {f["id"] for f in res["figures"]}
    assert {"fig_heldout", "fig_best_tracking"} <= ids
    assert (h["gate_example"] is None) == ("fig_gate_example" not in ids)
    for name in (n for n, *_ in LEARNERS):          # every learner's model file, for run
        from viscoarm.report.stages import slug
        assert (out / "models" / f"{slug('gen_' + name)}.npz").is_file()


def test_best_tracking_command_runs_as_printed_from_another_folder(quick_study, tmp_path):
    import os
    import shlex
    import shutil
    import subprocess
    from viscoarm.loop.metrics import quantisation_floor
    out, res, _ = quick_study
    b = res["beyond"]["best_tracking"]
    np.testing.assert_allclose(b["floor"], quantisation_floor([16384, 4096]))
    argv = shlex.split(b["command"])
    exe = shutil.which("viscoarm", path=os.path.dirname(sys.executable))
    if exe is None:
        pytest.skip("the viscoarm console script is not installed beside this Python")
    done = subprocess.run([exe, *argv[1:], "--json"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    np.testing.assert_allclose(json.loads(done.stdout)["rmse"], b["rmse"], rtol=1e-9)
    assert b["rmse_test"][0] == b["rmse"]
def test_a_failed_file_write_fails_its_stage_and_skips_the_dependants(study_copy, monkeypatch):
    """Runs and figures are written on the writer thread; a write that fails there fails the
    stage (no entry committed), exactly as an error in its computation would."""
    from viscoarm.loop.run import Run
    out, _ = study_copy
    for p in (out / "cache").glob("c_sweep-*/entry.json"):
        p.unlink()
    real = Run.save

    def broken(self, path):
        if "svr_C" in str(path):
            raise OSError(28, "No space left on device")
        return real(self, path)
    monkeypatch.setattr(Run, "save", broken)
    res = reproduce(out, quick=True)
    st = {s["id"]: s for s in res["stages"]}
    assert st["c_sweep"]["status"] == "failed" and "No space left" in st["c_sweep"]["error"]
    assert not list((out / "cache").glob("c_sweep-*/entry.json"))
    for dep in ("feedforward", "hand_path", "autotune", "refinement"):
        assert st[dep]["status"] == "skipped"
    assert res["complete"] is False and validate(res) == []


TWO_JOBS = r"""
import json, multiprocessing, sys
from viscoarm.report import drawing
from viscoarm.cli.main import main
drawn = []
real = drawing.FigureProcess.submit
def submit(self, fn):
    ticket = real(self, fn)
    drawn.append(ticket is not None)
    return ticket
drawing.FigureProcess.submit = submit
code = main(["reproduce", "--quick", "--jobs", "2", "--out", sys.argv[1]])
left = [p.name for p in multiprocessing.active_children() if p.name == "viscoarm-figures"]
print("RESULT " + json.dumps({"code": code, "drawn": drawn, "left": left}))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked helpers (Linux)")
def test_two_jobs_give_the_same_numbers_and_the_same_figure_files(quick_study, tmp_path):
    """With two jobs (helpers forked with the compiled loop loaded, every figure and the
    animation drawn in the drawing process, the held-out plans made in the helpers, the
    animation stage moved after its needs) the tables and the figure files are those of the
    one-job study (--quick's default), but for the autotune figure, which plots wall times;
    the drawing process has ended when the command returns."""
    import subprocess
    out1, cold, _ = quick_study
    out2 = tmp_path / "two"
    p = subprocess.run([sys.executable, "-c", TWO_JOBS, str(out2)], capture_output=True,
                       text=True, timeout=900)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
    assert lines, p.stderr[-2000:]
    got = json.loads(lines[-1][len("RESULT "):])
    assert got["code"] == 0 and got["left"] == [], got
    two = json.loads((out2 / "results.json").read_text())
    assert two["study"]["n_jobs"] == 2 and tables(two) == tables(cold)
    files = sorted(f.name for f in (out1 / "figures").iterdir())
    assert files == sorted(f.name for f in (out2 / "figures").iterdir())
    assert len(got["drawn"]) == len(files) and all(got["drawn"])   # all drawn over there
    differ = [n for n in files if (out1 / "figures" / n).read_bytes()
              != (out2 / "figures" / n).read_bytes()]
    assert differ in ([], ["fig_autotune.png"]), differ
