"""The shipped held-out benchmark and the excitation set: what the issue asks of them."""
from __future__ import annotations

import math

import numpy as np
import pytest

from viscoarm.dynamics.rigid import forward_kinematics
from viscoarm.params import load_params
from viscoarm.studies.excitation import POSTURES_DEG, excitation_trajectories
from viscoarm.studies.heldout import (DESIGN, build_case, heldout_index, heldout_path,
                                      load_heldout)
from viscoarm.trajectories import Q_START, load_trajectory_csv

P = load_params("paper")


@pytest.fixture(scope="module")
def cases():
    return load_heldout(P)


def test_design_as_asked(cases):
    assert len(cases) >= 24
    d = np.array([c["distance_m"] for c in DESIGN])
    T = np.array([c["duration_s"] for c in DESIGN])
    assert d.min() >= 0.02 and d.max() <= 0.10 and T.min() >= 0.6 and T.max() <= 2.0
    assert sum(c["bulge_m"] != 0 for c in DESIGN) >= 6                  # curved paths
    starts = {tuple(c["q_start_deg"]) for c in DESIGN}
    assert len(starts - {(30.0, 90.0)}) >= 2                              # other postures
    dirs = sorted(c["direction_deg"] for c in DESIGN if c["q_start_deg"] == [30.0, 90.0])
    gaps = np.diff(dirs + [dirs[0] + 360])
    assert gaps.max() <= 60                             # all around the start posture
    for c, tr in zip(DESIGN, cases):                    # the files are the design
        assert tr.name == c["name"]
        np.testing.assert_allclose(tr.q[0], np.radians(c["q_start_deg"]), atol=1e-10)
        hand = forward_kinematics(tr.q, P)
        if c["bulge_m"] == 0:
            a = math.radians(c["direction_deg"])
            np.testing.assert_allclose(hand[-1] - hand[0], c["distance_m"]
                                       * np.array([math.cos(a), math.sin(a)]), atol=1e-9)


def test_files_equal_the_generator_output(cases):
    for c, tr in zip(DESIGN, cases):
        ref = build_case(P, c)
        for a, b in ((tr.q, ref.q), (tr.qd, ref.qd), (tr.qdd, ref.qdd)):
            np.testing.assert_allclose(a, b, atol=1e-9)


def test_within_limits_and_usable_as_viscoarm_run_trajectories(cases):
    a = P.arm
    for tr in cases:
        assert np.all(tr.q >= np.array(a.q_min)) and np.all(tr.q <= np.array(a.q_max))
        assert np.all(np.abs(tr.qd) <= np.array(a.qd_max))
        assert np.all(tr.qd[0] == 0) and np.all(tr.qd[-1] == 0)      # starts and ends at rest
    tr = cases[5]
    via_csv = load_trajectory_csv(heldout_path(tr.name), P)
    np.testing.assert_allclose(via_csv.q, tr.q, atol=1e-4)
    assert len(load_heldout(P, quick=True)) == len(heldout_index()["cases"][::3])


def test_no_benchmark_case_is_in_the_excitation_set(cases):
    ex = excitation_trajectories(P)
    assert len(ex) == 36 and len(excitation_trajectories(P, quick=True)) == 12
    assert {tuple(p) for p in POSTURES_DEG} >= {(30.0, 90.0)}
    for tr in cases:
        for e in ex:
            same = (len(e.t) == len(tr.t) and np.allclose(e.q, tr.q, atol=1e-6))
            assert not same, (tr.name, e.name)
    assert np.allclose(ex[0].q[0], Q_START)
