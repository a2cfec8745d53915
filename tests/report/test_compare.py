"""The findings are computed from the numbers: the same code says "agree" for numbers shaped
like the paper's and "differ" for numbers that are not."""
from __future__ import annotations

import numpy as np

from viscoarm.report import compare, paper


def _rows3(values: dict, std=0.0):
    return [{"C": c, "rmse": list(v), "rmse_std": [std, std]} for c, v in values.items()]


def _verdicts(findings, *words):
    return [f["verdict"] for f in findings if all(w in f["text"] for w in words)]


def test_table3_paper_shaped_numbers_agree():
    half = {c: tuple(0.5 * np.asarray(v)) for c, v in paper.TABLE3_READ.items()}
    f = compare.table3(_rows3(half, 1e-4), n_seeds=3)
    assert _verdicts(f, "Link 2: the smallest RMSE is at C = 0.1 in both") == ["agree"]
    assert _verdicts(f, "Link 1: the smallest RMSE is at C = 0.1 in both") == ["agree"]
    assert _verdicts(f, "Link 2, large C") == ["agree"]
    assert _verdicts(f, "rank correlation", "1.00") == ["agree", "agree"]
    scale = [x for x in f if x["text"].startswith("Scale")][0]
    assert "0.50 times the paper's on link 1" in scale["text"] and scale["verdict"] == "differ"
    assert any("read here as 0.0206" in x["text"] for x in f)       # C = 7 is in the rows


def test_table3_reversed_shape_differs():
    # RMSE falling with C: best at C = 100, flat nowhere - the opposite of the paper
    rev = {c: (0.02 / (1 + np.log10(c) + 3), 0.02 / (1 + np.log10(c) + 3))
           for c in paper.TABLE3}
    f = compare.table3(_rows3(rev), n_seeds=1)
    assert _verdicts(f, "Link 2: the paper's RMSE is smallest at C = 0.1") == ["differ"]
    assert _verdicts(f, "Link 2, large C") == ["differ"]     # ours is best there
    assert _verdicts(f, "Link 2, small C") == ["agree"]      # worst in both
    assert _verdicts(f, "Link 2: rank correlation") == ["differ"]
    assert any("one sensor-noise seed" in x["text"] for x in f)


def test_table4_ordering_from_numbers():
    good = [{"feedforward": "none", "rmse": [0.014, 0.015]},
            {"feedforward": "mechanical", "rmse": [0.009, 0.008]},
            {"feedforward": "svr", "rmse": [0.005, 0.004]}]
    f = compare.table4(good)
    assert _verdicts(f, "Link 1: our order is svr < mechanical < none") == ["agree"]
    assert _verdicts(f, "The mechanical-model feedforward changes the RMSE",
                     "-36 % (link 1)") == ["differ"]
    bad = [{"feedforward": "none", "rmse": [0.005, 0.004]},
           {"feedforward": "mechanical", "rmse": [0.009, 0.008]},
           {"feedforward": "svr", "rmse": [0.014, 0.015]}]
    f = compare.table4(bad)
    assert _verdicts(f, "Link 2: our order is none < mechanical < svr") == ["differ"]
    assert any("0.206 / 0.0174" in x["text"] and x["verdict"] == "note" for x in f)
    # the paper's improvements (Table 4 none vs Table 3 at C = 0.1) reproduced exactly: agree
    exact = [{"feedforward": k, "rmse": list(v)} for k, v in paper.TABLE4_READ.items()]
    f = compare.table4(exact)
    assert _verdicts(f, "The SVR feedforward changes") == ["agree"]
    assert _verdicts(f, "The mechanical-model feedforward changes") == ["agree"]


def test_table4_row_consistency_with_table3():
    rows = [{"feedforward": "none", "rmse": [0.014, 0.015]},
            {"feedforward": "mechanical", "rmse": [0.009, 0.008]},
            {"feedforward": "svr", "rmse": [0.005, 0.004]}]
    same = [{"C": 0.1, "rmse": [0.005, 0.004]}]
    assert any("equals our Table 3 row" in x["text"]
               for x in compare.table4(rows, same, [0.1, 0.1]))
    other = [{"C": 0.1, "rmse": [0.006, 0.004]}]
    assert _verdicts(compare.table4(rows, other, [0.1, 0.1]), "differs from our Table 3") == \
        ["differ"]


def test_operator_findings():
    rows = [{"k": k, "mismatch": 1.0, "rmse": [0.01 - k / 100, 0.01], "stable": k < 0.6,
             "robust": None if k == 0 else k < 0.5, "lipschitz": None}
            for k in (0.0, 0.2, 0.4, 0.5, 0.6)]
    ab = [{"feedforward": "none", "mismatch": 1.0, "k": 0.3, "rmse_without": [0.02, 0.02],
           "rmse_with": [0.01, 0.03], "improvement": [0.5, -0.5]}]
    f = compare.operator(rows, 0.68, ab, 0.3)
    assert any("stable for k up to 0.5" in x["text"] and "k up to 0.4" in x["text"] for x in f)
    assert any("sufficient, not necessary" in x["text"] for x in f)
    assert _verdicts(f, "Ablation") == ["differ"]
    assert any("0.680" in x["text"] for x in f)


def test_refinement_and_autotune_findings():
    f = compare.refinement([{"iteration": 0, "rmse": [0.006, 0.005]},
                            {"iteration": 1, "rmse": [0.004, 0.004]},
                            {"iteration": 2, "rmse": [0.005, 0.003]}])
    assert "best 0.004 rad at iteration 1" in f[0]["text"] and "not monotone" in f[0]["text"]
    assert f[1]["text"].endswith("; monotone.")
    rows = [{"iteration": 0, "rmse": [0.006, 0.005]}, {"iteration": 1, "rmse": [0.004, 0.004]}]
    plain = [{"iteration": 0, "rmse": [0.008, 0.007]}, {"iteration": 1, "rmse": [0.007, 0.006]}]
    f = compare.refinement(rows, plain, 0.3)
    assert len(f) == 5 and "without the operator loop" in f[2]["text"]
    assert "best 0.007 rad at iteration 1" in f[2]["text"] and "1.43 at k = 0.3" in f[4]["text"]
    assert len(compare.refinement(rows, plain)) == 4 and len(compare.refinement(rows)) == 2
    f = compare.autotune([{"method": "sweep", "C": [0.1, 0.1], "epsilon": [0.01, 0.01],
                           "gamma": ["paper", "paper"], "rmse_test": [0.006, 0.005]},
                          {"method": "cv-tracking", "C": [0.1, 1.0], "epsilon": [0.05, 0.05],
                           "gamma": ["paper", "paper"], "rmse_test": [0.003, 0.006]}])
    assert "cv-tracking" in f[0]["text"] and "sweep's choice gives 0.006" in f[0]["text"]
    assert "with sweep" in f[1]["text"]
