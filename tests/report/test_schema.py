"""The results.json validator: accepts what the schema describes, rejects the rest with a path."""
from __future__ import annotations

import copy

from viscoarm.report.schema import SCHEMA, validate


def test_scalars_and_enums():
    assert validate(1, {"type": "integer"}) == []
    assert validate(True, {"type": "integer"})          # bool is not an integer
    assert validate(1.5, {"type": "integer"})
    assert validate(1.5, {"type": "number"}) == []
    assert validate(float("nan"), {"type": "number"})   # JSON has no NaN
    assert validate(float("inf"), {"type": ["number", "null"]})
    assert validate(None, {"type": ["number", "null"]}) == []
    assert validate("svr", {"enum": ["none", "svr"]}) == []
    assert validate("SVR", {"enum": ["none", "svr"]})
    assert validate(-1, {"type": "number", "minimum": 0}) == ["$: expected >= 0, got -1"]


def test_objects_arrays_paths():
    sch = {"type": "object", "required": ["a"],
           "properties": {"a": {"type": "array", "items": {"type": "number"}, "minItems": 2,
                                "maxItems": 2}}}
    assert validate({"a": [1, 2.5]}, sch) == []
    assert validate({}, sch) == ["$: expected key 'a', got none"]
    assert validate({"a": [1]}, sch) == ["$.a: expected at least 2 items, got 1"]
    assert validate({"a": [1, 2, 3]}, sch) == ["$.a: expected at most 2 items, got 3"]
    errs = validate({"a": [1, "x"]}, sch)
    assert len(errs) == 1 and errs[0].startswith("$.a[1]: expected number")
    extra = {"type": "object", "additionalProperties": {"type": "string"}}
    assert validate({"x": "y"}, extra) == [] and validate({"x": 1}, extra)
    alt = {"anyOf": [{"type": "null"}, {"type": "string"}]}
    assert validate(None, alt) == [] and validate("s", alt) == [] and validate(1, alt)


def _minimal() -> dict:
    pair = [0.01, 0.02]
    return {
        "format": "viscoarm-results", "format_version": 1, "version": "0.1.0",
        "created": "2024-01-01T00:00:00", "complete": True,
        "study": {"preset": "paper", "seed": 0, "quick": True, "noise_seeds": [0], "n_modes": 0,
                  "n_jobs": 1, "trajectory": {}},
        "params": {"name": "paper", "sample_time": 0.01, "arm": {}, "equipment": {}},
        "assumptions": [{"name": "a", "value": 1, "unit": "-", "source": "s", "why": "w"}],
        "table3": [{"C": 0.1, "rmse": pair}], "table4": [{"feedforward": "svr", "rmse": pair}],
        "chosen_C": [0.1, 0.1],
        "paper": {"table3": [{"C": 0.1, "rmse": pair}],
                  "table4": [{"feedforward": "none", "rmse": pair}], "typos": []},
        "comparisons": {"table3": [{"topic": "table3", "verdict": "agree", "text": "t"}]},
        "figures": [{"id": "f", "title": "t", "caption": "Figure 6: c", "file": "figures/f.png",
                     "paper_figure": 6}],
        "runs": [{"name": "r", "stage": "c_sweep", "file": "runs/c_sweep/r", "rmse": pair}],
        "stages": [{"id": "c_sweep", "number": "3", "title": "t", "status": "cached",
                    "wall_s": 0.1, "key": "k"}],
        "timings": {"stages": {"c_sweep": 0.1}, "total_wall_s": 1.0},
        "wall_time_s": 1.0,
    }


def test_results_schema_accepts_a_minimal_document_and_names_errors():
    doc = _minimal()
    assert validate(doc, SCHEMA) == []
    bad = copy.deepcopy(doc)
    bad["table3"][0]["rmse"] = [0.01]
    assert validate(bad, SCHEMA) == ["$.table3[0].rmse: expected at least 2 items, got 1"]
    bad = copy.deepcopy(doc)
    bad["table4"][0]["feedforward"] = "pid"
    assert validate(bad, SCHEMA)[0].startswith("$.table4[0].feedforward: expected one of")
    bad = copy.deepcopy(doc)
    del bad["wall_time_s"]
    assert validate(bad, SCHEMA) == ["$: expected key 'wall_time_s', got none"]
    bad = copy.deepcopy(doc)
    bad["comparisons"]["table3"][0]["verdict"] = "maybe"
    assert validate(bad, SCHEMA)
    bad = copy.deepcopy(doc)
    bad["stages"][0]["status"] = "done"
    assert validate(bad, SCHEMA)
