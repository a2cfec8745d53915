"""What the learned feedforward must show, measured as the studies measure it.

- the default learner beats the mechanical model on >= 90 % of the held-out cases (both links)
  and is never worse than 1.1x it;
- on the default reach it is below 0.4x no feedforward on both links;
- its gate is at work: a held-out case where a raw correction hurt and the gated one does not;
- the best configuration of the building blocks is within 5x the encoder floor on the default
  reach (mean over the held-out test seeds), and its printed command line, run from another
  directory, gives the reported RMSE.
"""
from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys

import numpy as np
import pytest

from viscoarm.learning.modelfile import load_model, save_model
from viscoarm.learning.planned import plan_many
from viscoarm.learning.residual import ResidualSVRFeedforward
from viscoarm.params import load_params
from viscoarm.studies.benchmark import gate_example, heldout_benchmark, summarise_heldout
from viscoarm.studies.best_tracking import best_tracking, command_line
from viscoarm.studies.generalisation import DEFAULT_LEARNER, LEARNERS, train_learners
from viscoarm.studies.spec import RunSpec, execute
from viscoarm.trajectories import default_trajectory

P = load_params("paper")


@pytest.fixture(scope="module")
def learners():
    keep = (DEFAULT_LEARNER, "paper/target")
    members, _ = train_learners(P, seed=0, learners=[l for l in LEARNERS if l[0] in keep])
    return members


@pytest.fixture(scope="module")
def heldout(learners):
    return heldout_benchmark(P, learners)


def test_default_learner_is_never_worse_than_the_mechanical_model_on_heldout(heldout):
    s = summarise_heldout(heldout, [DEFAULT_LEARNER])[0]
    assert s["n_cases"] >= 24
    assert s["beats_mechanical"] >= 0.9, s
    assert s["worst_ratio_mechanical"] <= 1.1, s


def test_the_gate_is_at_work_on_a_heldout_case(heldout, learners):
    ex = gate_example(heldout, learners, prefer=DEFAULT_LEARNER)
    assert ex is not None
    base = np.asarray(ex["rmse_base"])
    assert np.max(np.asarray(ex["rmse_raw"]) / base) > 1.0
    assert np.max(np.asarray(ex["rmse_gated"]) / base) <= 1.0
    raw = summarise_heldout(heldout, list(learners), variant="raw")
    gated = summarise_heldout(heldout, list(learners))
    for r, g in zip(raw, gated):   # against its base, the gate does not make the worst worse
        base = "mechanical" if hasattr(learners[g["learner"]], "mech") else "none"
        assert g[f"worst_ratio_{base}"] <= r[f"worst_ratio_{base}"] + 0.05, (g, r)


def test_default_learner_below_04_of_no_feedforward_on_the_default_reach(learners):
    traj = default_trajectory(P)                # the generalisation study's run: study's arm,
    rm = {name: execute(RunSpec(params=P, traj=traj, feedforward=ff, seed=3000)).rmse()
          for name, ff in (("none", "none"), ("learner", learners[DEFAULT_LEARNER]))}
    assert np.all(rm["learner"] < 0.4 * rm["none"]), rm


def _viscoarm():
    exe = shutil.which("viscoarm", path=os.path.dirname(sys.executable))
    if exe is None:
        pytest.skip("the viscoarm console script is not installed beside this Python")
    return exe


def test_best_tracking_within_5x_the_floor_and_its_command_reproduces(learners, tmp_path):
    traj = default_trajectory(P)
    path = save_model(learners[DEFAULT_LEARNER].model, tmp_path / "learner.npz",
                      meta={"target": "residual"})
    member = ResidualSVRFeedforward(P, load_model(path))        # as viscoarm run loads it
    res = best_tracking(P, traj, {DEFAULT_LEARNER: plan_many(member, [traj])[0][1]})
    floor = np.asarray(res["floor"])
    np.testing.assert_allclose(floor, [1.107e-4, 4.428e-4], rtol=1e-3)
    assert np.all(np.asarray(res["rmse_test_mean"]) <= 5.0 * floor), res["rmse_test_mean"]
    cmd = shlex.split(command_line(res["best"], model_path=path))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = subprocess.run([_viscoarm(), *cmd[1:], "--json"], cwd=elsewhere, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    np.testing.assert_allclose(json.loads(out.stdout)["rmse"], res["rmse"], rtol=1e-9)
