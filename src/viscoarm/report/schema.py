"""The schema of ``results.json`` and a small validator for it (no dependency).

:data:`SCHEMA` is written in a subset of JSON Schema (draft 2020-12 keywords ``type``,
``properties``, ``required``, ``items``, ``enum``, ``minItems``, ``maxItems``, ``minimum``,
``additionalProperties`` (as a schema), ``anyOf``), so a full JSON Schema validator accepts it
too; :func:`validate` implements exactly that subset. The study writes it beside the results as
``results.schema.json``. The layout is documented in ``docs/RESULTS.md``.
"""
from __future__ import annotations

import math

from ..params import INTEGRATORS

RMSE_PAIR = {"type": "array", "items": {"type": ["number", "null"], "minimum": 0},
             "minItems": 2, "maxItems": 2}
NUM_PAIR = {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 2,
            "maxItems": 2}
FINDINGS = {"type": "array", "items": {
    "type": "object", "required": ["topic", "verdict", "text"],
    "properties": {"topic": {"type": "string"},
                   "verdict": {"enum": ["agree", "differ", "note"]},
                   "text": {"type": "string"}}}}
STAGE_IDS = ["viscoelasticity", "training", "c_sweep", "feedforward", "hand_path", "operator",
             "generalisation", "autotune", "refinement", "best_tracking", "linear_analysis",
             "animation"]
FF_KINDS = ["none", "mechanical", "svr"]


def _obj(required: dict, optional: dict | None = None) -> dict:
    return {"type": "object", "required": list(required),
            "properties": {**required, **(optional or {})}}


def _rows(item: dict) -> dict:
    return {"type": "array", "items": item}


FRACTION = {"type": "number", "minimum": 0}
HELDOUT_SUMMARY = _rows(_obj({"learner": {"type": "string"}, "variant": {"enum": ["gated", "raw"]},
                             "n_cases": {"type": "integer", "minimum": 1},
                             "beats_mechanical": FRACTION,
                             "worst_ratio_mechanical": {"type": "number", "minimum": 0},
                             "worst_ratio_mechanical_links": RMSE_PAIR,
                             "mean_ratio_mechanical": RMSE_PAIR,
                             "worst_case_mechanical": {"type": "string"},
                             "beats_none": FRACTION,
                             "worst_ratio_none": {"type": "number", "minimum": 0}}))
HELDOUT = _obj({"cases": {"type": "array", "items": {"type": "string"}, "minItems": 1},
                "seeds": {"type": "array", "items": {"type": "integer"}, "minItems": 1},
                "n_modes": {"type": "integer", "minimum": 0},
                "rows": _rows(_obj({"learner": {"type": "string"},
                                    "variant": {"enum": ["gated", "raw", "-"]},
                                    "trajectory": {"type": "string"}, "rmse": RMSE_PAIR})),
                "summary": HELDOUT_SUMMARY, "summary_raw": HELDOUT_SUMMARY,
                "default_learner": {"type": "string"},
                "gate_example": {"anyOf": [{"type": "null"}, _obj({
                    "learner": {"type": "string"}, "trajectory": {"type": "string"},
                    "base": {"enum": ["mechanical", "none"]}, "rmse_raw": RMSE_PAIR,
                    "rmse_gated": RMSE_PAIR, "rmse_base": RMSE_PAIR})]}})
BEST_CONFIG = _obj({"feedforward": {"type": "string"},
                    "feedback": {"enum": ["viscoelastic", "pd"]},
                    "structure": {"enum": ["none", "coprime", "observer", "both"]},
                    "k": {"type": "number", "minimum": 0},
                    "fc_velocity": {"type": "number", "minimum": 0},
                    "fc_diff": {"type": ["number", "null"]}})
BEST_TRACKING = _obj({"command": {"type": "string"}, "rmse": RMSE_PAIR, "floor": RMSE_PAIR,
                      "best": BEST_CONFIG, "ratio_to_floor": RMSE_PAIR,
                      "rmse_test": _rows(RMSE_PAIR), "rmse_test_mean": RMSE_PAIR,
                      "command_seed": {"type": "integer", "minimum": 0},
                      "n_modes": {"type": "integer", "minimum": 0},
                      "seeds": _obj({"search": {"type": "array", "minItems": 1},
                                     "test": {"type": "array", "minItems": 1}})},
                     {"heldout": {"anyOf": [{"type": "null"}, _obj({
                         "ratio_to_floor_mean": RMSE_PAIR, "ratio_to_floor_max": RMSE_PAIR,
                         "rows": _rows(_obj({"trajectory": {"type": "string"},
                                             "rmse": RMSE_PAIR,
                                             "ratio_to_floor": RMSE_PAIR}))})]},
                      "command_note": {"type": "string"},
                      "search": _obj({"criterion": {"type": "string"},
                                      "step1": {"type": "array"}, "step2": {"type": "array"}})})


SCHEMA = _obj({
    "format": {"enum": ["viscoarm-results"]},
    "format_version": {"enum": [1]},
    "version": {"type": "string"},
    "created": {"type": "string"},
    "complete": {"type": "boolean"},
    "study": _obj({"preset": {"type": "string"}, "seed": {"type": "integer", "minimum": 0},
                   "quick": {"type": "boolean"},
                   "noise_seeds": {"type": "array", "items": {"type": "integer"},
                                   "minItems": 1},
                   "n_modes": {"type": "integer", "minimum": 0},
                   "n_jobs": {"type": "integer"}, "trajectory": {"type": "object"}}, {
                   "integrator": {"enum": list(INTEGRATORS)},
                   "viscoelasticity": _obj({"entry": {"type": "string"},
                                            "source": {"type": ["string", "null"]},
                                            "default": {"type": "boolean"},
                                            "sha256": {"type": "string"},
                                            "R": {"type": "array", "minItems": 2,
                                                  "maxItems": 2},
                                            "D": {"type": "array", "minItems": 2,
                                                  "maxItems": 2}}),
                   "trajectory_file": {"anyOf": [{"type": "null"}, _obj({
                       "path": {"type": "string"}, "sha256": {"type": "string"},
                       "name": {"type": "string"}})]}}),
    "params": _obj({"name": {"type": "string"}, "sample_time": {"type": "number"},
                    "arm": {"type": "object"}, "equipment": {"type": "object"}}),
    "assumptions": {"type": "array", "minItems": 1, "items": _obj({
        "name": {"type": "string"}, "value": {}, "unit": {"type": "string"},
        "source": {"type": "string"}, "why": {"type": "string"}})},
    "table3": _rows(_obj({"C": {"type": "number", "minimum": 0}, "rmse": RMSE_PAIR})),
    "table4": _rows(_obj({"feedforward": {"enum": FF_KINDS}, "rmse": RMSE_PAIR})),
    "chosen_C": {"anyOf": [{"type": "null"}, NUM_PAIR]},
    "paper": _obj({"table3": _rows(_obj({"C": {"type": "number"}, "rmse": RMSE_PAIR})),
                   "table4": _rows(_obj({"feedforward": {"enum": FF_KINDS},
                                         "rmse": RMSE_PAIR})),
                   "typos": {"type": "array"}}),
    "comparisons": {"type": "object", "additionalProperties": FINDINGS},
    "figures": _rows(_obj({"id": {"type": "string"}, "title": {"type": "string"},
                           "caption": {"type": "string"}, "file": {"type": "string"},
                           "paper_figure": {"type": ["integer", "null"]}})),
    "runs": _rows(_obj({"name": {"type": "string"}, "stage": {"enum": STAGE_IDS},
                        "file": {"type": "string"}, "rmse": RMSE_PAIR})),
    "stages": _rows(_obj({"id": {"enum": STAGE_IDS}, "number": {"type": "string"},
                          "title": {"type": "string"},
                          "status": {"enum": ["computed", "cached", "failed", "skipped"]},
                          "wall_s": {"type": "number", "minimum": 0},
                          "key": {"type": "string"}},
                         {"compute_s": {"type": ["number", "null"]},
                          "error": {"type": ["string", "null"]}})),
    "timings": _obj({"stages": {"type": "object",
                                "additionalProperties": {"type": "number", "minimum": 0}},
                     "total_wall_s": {"type": "number", "minimum": 0}}),
    "wall_time_s": {"type": "number", "minimum": 0},
}, {
    "device": _obj({"url": {"type": "string"}, "stages": {"type": "object"}},
                   {"lockstep": {"type": "boolean"}, "hold": {"type": "boolean"},
                    "counts_per_rev": {"type": "array", "items": {"type": "integer"}},
                    "measured": {"type": "integer", "minimum": 0},
                    "replayed": {"type": "integer", "minimum": 0}}),
    "viscoelasticity": {"type": "object"},
    "training": _obj({"rows": _rows(_obj({"seed": {"type": "integer"},
                                          "n_samples": {"type": "integer", "minimum": 2}}))}),
    "c_sweep": _obj({"rows": _rows(_obj({"C": {"type": "number"}, "rmse": RMSE_PAIR,
                                         "rmse_std": RMSE_PAIR,
                                         "rmse_seeds": _rows(RMSE_PAIR)})),
                     "chosen_C": NUM_PAIR}),
    "feedforward": _obj({"rows": _rows(_obj({"feedforward": {"enum": FF_KINDS},
                                             "rmse": RMSE_PAIR, "rmse_std": RMSE_PAIR})),
                         "C": NUM_PAIR}),
    "hand_path": _obj({"rows": _rows(_obj({"feedforward": {"enum": FF_KINDS},
                                           "hand_rmse_m": {"type": ["number", "null"]}}))}),
    "operator": _obj({
        "k_sweep": _obj({"rows": _rows(_obj({"k": {"type": "number"},
                                             "mismatch": {"type": "number"},
                                             "rmse": RMSE_PAIR, "stable": {"type": "boolean"},
                                             "lipschitz": {"type": ["number", "null"]},
                                             "robust": {"type": ["boolean", "null"]}})),
                         "k_crit": {"type": ["number", "null"]}}),
        "ablation": _obj({"rows": _rows(_obj({"feedforward": {"type": "string"},
                                              "mismatch": {"type": "number"},
                                              "rmse_without": RMSE_PAIR,
                                              "rmse_with": RMSE_PAIR,
                                              "improvement": NUM_PAIR}))})}),
    "beyond": _obj({}, {
        "generalisation": _obj({"rows": _rows(_obj({"learner": {"type": "string"},
                                                    "trajectory": {"type": "string"},
                                                    "seen": {"type": "boolean"},
                                                    "rmse": RMSE_PAIR}))}, {"heldout": HELDOUT}),
        "best_tracking": BEST_TRACKING,
        "autotune": _obj({"rows": _rows(_obj({"method": {"type": "string"}, "C": NUM_PAIR,
                                              "rmse_test": RMSE_PAIR,
                                              "cost_s": {"type": "number", "minimum": 0}}))}),
        "refinement": _obj({"rows": _rows(_obj({"iteration": {"type": "integer",
                                                              "minimum": 0},
                                                "rmse": RMSE_PAIR}))}, {
            "rows_no_operator": _rows(_obj({"iteration": {"type": "integer", "minimum": 0},
                                            "rmse": RMSE_PAIR})),
            "k": {"type": "number"}})}),
    "linear_analysis": {"anyOf": [_obj({"skipped": {"type": "string"}}), _obj({
        "posture_rad": NUM_PAIR, "k": {"type": "number"},
        "n_modes": {"type": "integer", "minimum": 0},
        "comparison": _rows(_obj({"feedback": {"enum": ["viscoelastic", "pd", "lqr"]},
                                  "rmse": RMSE_PAIR,
                                  "feedback_gain_margin": {"type": "array"},
                                  "feedback_phase_margin_deg": {"type": "array"},
                                  "feedback_bandwidth_hz": {"type": "array"},
                                  "proposed_gain_margin": {"type": "array"},
                                  "proposed_phase_margin_deg": {"type": "array"},
                                  "proposed_bandwidth_hz": {"type": "array"}})),
        "critical_k": _obj({"python_control": {"type": "number"},
                            "bezout": {"type": "number"},
                            "proposed_loop_on_arm": {"type": "number"}}),
        "flexible_modes": _rows(_obj({"mode": {"type": "integer"},
                                      "open_loop_hz": {"type": "number"},
                                      "open_loop_damping": {"type": "number"},
                                      "decays_within_tick": {"type": "boolean"}})),
        "analyses": {"type": "object"}})]},
    "animation": _obj({"fps": {"type": "number", "minimum": 0}}),
})

_TYPES = {"object": dict, "array": list, "string": str, "boolean": bool}


def _is(value, t: str) -> bool:
    if t == "null":
        return value is None
    if t == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if t == "number":
        return (isinstance(value, (int, float)) and not isinstance(value, bool)
                and math.isfinite(value))
    return isinstance(value, _TYPES[t])


def validate(obj, schema: dict = SCHEMA, path: str = "$") -> list[str]:
    """Errors of ``obj`` against ``schema`` (empty if valid), as ``"path: message"`` lines.

    Numbers must be finite (JSON has no NaN/inf; the study writes null for them).
    """
    errs: list[str] = []
    if "anyOf" in schema:
        if not any(not validate(obj, s, path) for s in schema["anyOf"]):
            errs.append(f"{path}: expected one of {len(schema['anyOf'])} alternatives, got "
                        f"{obj!r:.60}")
        return errs
    if "enum" in schema and obj not in schema["enum"]:
        return [f"{path}: expected one of {schema['enum']}, got {obj!r:.60}"]
    t = schema.get("type")
    if t is not None:
        types = t if isinstance(t, list) else [t]
        if not any(_is(obj, x) for x in types):
            return [f"{path}: expected {' or '.join(types)}, got {type(obj).__name__} "
                    f"{obj!r:.60}"]
    if isinstance(obj, (int, float)) and not isinstance(obj, bool) and "minimum" in schema:
        if obj < schema["minimum"]:
            errs.append(f"{path}: expected >= {schema['minimum']}, got {obj!r}")
    if isinstance(obj, dict):
        for k in schema.get("required", []):
            if k not in obj:
                errs.append(f"{path}: expected key {k!r}, got none")
        props = schema.get("properties", {})
        extra = schema.get("additionalProperties")
        for k, v in obj.items():
            if k in props:
                errs += validate(v, props[k], f"{path}.{k}")
            elif isinstance(extra, dict):
                errs += validate(v, extra, f"{path}.{k}")
    if isinstance(obj, list):
        if "minItems" in schema and len(obj) < schema["minItems"]:
            errs.append(f"{path}: expected at least {schema['minItems']} items, got {len(obj)}")
        if "maxItems" in schema and len(obj) > schema["maxItems"]:
            errs.append(f"{path}: expected at most {schema['maxItems']} items, got {len(obj)}")
        if "items" in schema:
            for i, v in enumerate(obj):
                errs += validate(v, schema["items"], f"{path}[{i}]")
    return errs
