"""Pieces of the stages that can be checked alone: names, assumptions, the parallel Lipschitz
estimates against the operator study's own, the paper's numbers."""
from __future__ import annotations

import pytest

from viscoarm.params import assumptions, load_params
from viscoarm.report import paper
from viscoarm.report.assumptions import collect_assumptions
from viscoarm.report.stages import STAGES, slug


def test_slug_has_no_dots_or_separators():
    assert slug("svr_C0.1") == "svr_C0p1" and slug("svr_C0.01") == "svr_C0p01"
    assert slug("gen_paper/target__reach-1.5s") == "gen_paper_target_reach-1p5s"
    assert slug("") == "run"


def test_stage_graph_is_ordered():
    seen = set()
    for s in STAGES:
        assert set(s.needs) <= seen, s.id
        seen.add(s.id)
    assert [s.number for s in STAGES] == ["1", "2", "3", "4", "5", "6", "7a", "7b", "7c", "7d",
                                          "8", "9"]


def test_assumptions_cover_params_and_module_constants():
    from viscoarm.control.operators import FC_DIFF
    from viscoarm.control.velocity import FC_VELOCITY
    from viscoarm.control.system import DEFAULT_K
    from viscoarm.learning.train import DEFAULT_EPSILON
    from viscoarm.learning.dataset import DEFAULT_FC
    p = load_params("paper")
    got = {a["name"]: a for a in collect_assumptions(p)}
    for a in assumptions(p):
        assert got[a["name"]]["value"] == a["value"]
    assert got["control.k"]["value"] == DEFAULT_K
    assert got["svr.epsilon"]["value"] == DEFAULT_EPSILON
    assert got["training.fc_link2"]["value"] == DEFAULT_FC
    assert got["control.fc_velocity"]["value"] == FC_VELOCITY
    assert got["control.fc_diff"]["value"] == FC_DIFF
    assert got["trajectory.q_start"]["value"] == [30.0, 90.0]
    assert got["trajectory.reach"]["value"] == [0.06, 0.06]
    assert got["trajectory.timing"]["value"] == [1.0, 1.5, 3.5]
    assert all(a["why"] and a["unit"] for a in got.values())


def test_paper_numbers_and_readings():
    assert paper.TABLE3[7.0] == (0.206, 0.0131) and paper.TABLE3_READ[7.0] == (0.0206, 0.0131)
    assert paper.TABLE4["svr"] == (0.206, 0.0174)
    assert paper.TABLE4_READ["svr"] == paper.TABLE3[0.1]
    assert paper.TABLE4_READ["none"] == paper.TABLE4["none"]
    assert paper.paper_table3(0.05) == (0.0226, 0.0069) and paper.paper_table3(0.2) is None
    assert paper.typo("table3", 7.0, 0) is not None and paper.typo("table3", 7.0, 1) is None
    assert [r["C"] for r in paper.as_json()["table3"]] == [100.0, 10.0, 7.0, 1.0, 0.1, 0.05,
                                                         0.01]


@pytest.mark.parametrize("stage", [s.id for s in STAGES])
def test_settings_are_json_and_differ_between_seeds(stage):
    from viscoarm.report.config import canonical_json, make_config
    s = next(x for x in STAGES if x.id == stage)
    a = canonical_json(s.settings(make_config("paper", seed=0, quick=True)))
    b = canonical_json(s.settings(make_config("paper", seed=1, quick=True)))
    if stage in ("viscoelasticity", "hand_path", "animation"):
        assert a == b          # no random numbers (hand_path's, animation's come from upstream)
    else:
        assert a != b
