"""The studies' claims, checked on numbers (rigid arm, fast path; dead zone and noise present).

- Table 4: the SVR feedforward at its chosen C beats no feedforward and the
  mechanical-model feedforward on both links.
- Table 3 shape: the largest C (100) and the smallest (0.01) are both worse than the chosen C.
- Operator design: with +-30 % inertia mismatch the loop with k = 0.3 lowers the RMSE
  against the same loop without it; the k sweep finds k = 0.8 unstable and k = 0.3 stable.
- Generalisation: ``viscoarm train``'s default learner, trained without the test
  trajectories, beats no feedforward on both links on every unseen trajectory.
"""
import numpy as np
import pytest

from viscoarm.studies.generalisation import DEFAULT_LEARNER, generalisation, summarise_generalisation
from viscoarm.studies.operator import ablation, k_sweep
from viscoarm.studies.paper_tables import PAPER_CS, c_sweep, feedforward_comparison
from viscoarm.studies.training import collect_training_data
from viscoarm.trajectories import default_trajectory
from viscoarm.params import load_params

SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def setup():
    p = load_params("paper")
    traj = default_trajectory(p)
    datasets = [collect_training_data(p, traj, seed=s, n_modes=0) for s in SEEDS]
    return p, traj, datasets


@pytest.fixture(scope="module")
def sweep(setup):
    p, traj, datasets = setup
    return c_sweep(p, traj, datasets, Cs=PAPER_CS, seeds=SEEDS, n_modes=0)


def test_c_sweep_has_the_papers_shape(sweep):
    rows = {r["C"]: np.asarray(r["rmse"]) for r in sweep["rows"]}
    best = np.array([rows[c][j] for j, c in enumerate(sweep["chosen_C"])])
    assert all(0.01 <= c <= 1.0 for c in sweep["chosen_C"])     # a middle C wins
    assert np.all(rows[100.0] > 1.3 * best)                       # large C overfits the noise
    assert np.all(rows[0.01] > 1.3 * best)                        # very small C lags


def test_svr_beats_none_and_mechanical_on_both_links(setup, sweep):
    p, traj, datasets = setup
    res = feedforward_comparison(p, traj, datasets, C=sweep["chosen_C"], seeds=SEEDS, n_modes=0)
    r = {row["feedforward"]: np.asarray(row["rmse"]) for row in res["rows"]}
    assert np.all(r["svr"] < r["mechanical"])
    assert np.all(r["mechanical"] < r["none"])


def test_operator_reduces_rmse_under_mismatch_with_dead_zone(setup):
    p, traj, _ = setup
    assert p.equipment.deadzone_right[0] > 0          # the dead zone is present
    res = ablation(p, traj, k=0.3, mismatches=(0.7, 1.3), feedforwards=("none", "mechanical"),
                   n_modes=0)
    for row in res["rows"]:
        assert np.all(np.asarray(row["improvement"]) > 0.1), row


def test_k_sweep_finds_where_the_loop_is_stable(setup):
    p, traj, _ = setup
    res = k_sweep(p, traj, ks=(0.0, 0.3, 0.8), mismatches=(1.0,), n_modes=0, lipschitz=False)
    stable = {row["k"]: row["stable"] for row in res["rows"]}
    assert stable[0.0] and stable[0.3]
    assert not stable[0.8]


def test_default_learner_generalises_to_unseen_trajectories(setup):
    p, _, _ = setup
    res = generalisation(p, n_modes=0, quick=True)
    summary = {s["learner"]: s for s in summarise_generalisation(res)}
    assert summary[DEFAULT_LEARNER]["beats_none_on_all_unseen"]
    base = {r["trajectory"]: np.asarray(r["rmse"]) for r in res["rows"] if r["learner"] == "none"}
    unseen = [r for r in res["rows"] if r["learner"] == DEFAULT_LEARNER and not r["seen"]]
    assert len(unseen) >= 3
    for r in unseen:
        assert np.all(np.asarray(r["rmse"]) < base[r["trajectory"]]), r


def test_k_sweep_lipschitz_estimates_in_workers_equal_the_direct_estimate():
    """The k sweep's Lipschitz estimates, spread over two workers, are the estimates of
    lipschitz_estimate called directly (same seed, same signals)."""
    from viscoarm.control.lipschitz import lipschitz_estimate
    from viscoarm.studies.operator import k_sweep
    from viscoarm.trajectories import default_trajectory
    p = load_params("paper").replace(**{"arm.n_modes": 0})
    res = k_sweep(p, default_trajectory(p), ks=(0.0, 0.3), mismatches=(1.3,), seed=7, n_jobs=2)
    direct = lipschitz_estimate(p, 0.3, mismatch=1.3, plant="rigid", seed=7)
    row0, row = res["rows"]
    assert "lipschitz" not in row0                    # k = 0: no operator loop, no estimate
    assert row["lipschitz"] == direct["estimate"] and row["robust"] == direct["robust"]
    assert res["k_crit"] == direct["k_crit"]



def test_autotune_proxy_scores_equal_the_per_fold_refits(setup):
    """The proxy's grid on reused kernel matrices (two workers) against the reference: one
    SVRFeedforward per fold and grid point, as many fits as the grid has points."""
    from viscoarm.learning.svr import from_dataset
    from viscoarm.studies.autotune import _blocked_cv_mse, proxy_scores

    X, y = from_dataset(setup[2][0])
    grid = [(0.05, 0.01, "paper"), (100.0, 0.005, "paper"), (1.0, 0.05, "scale")]
    fast = proxy_scores(X, y, grid, n_jobs=2)
    assert fast.shape == (3, 2)
    for (C, e, g), row in zip(grid, fast):
        for j in range(2):
            ref = _blocked_cv_mse(X, y, j, C=C, epsilon=e, gamma=g, features="paper")
            assert row[j] == pytest.approx(ref, rel=1e-9)


def test_ablation_reusing_the_k_sweeps_runs_gives_the_same_rows(setup):
    from viscoarm.studies.operator import known_from_sweep

    p, traj, _ = setup
    sweep = k_sweep(p, traj, ks=(0.0, 0.3), mismatches=(1.3,), n_modes=0, lipschitz=False,
                    seed=4)
    calls = []
    known = known_from_sweep(sweep, "mechanical", 4)
    assert set(known) == {("mechanical", 1.3, None, 4), ("mechanical", 1.3, 0.3, 4)}
    reused = ablation(p, traj, k=0.3, mismatches=(1.3,), n_modes=0, seeds=(4,),
                      known_rmse=known, progress=calls.append)
    fresh = ablation(p, traj, k=0.3, mismatches=(1.3,), n_modes=0, seeds=(4,))
    assert reused["rows"] == fresh["rows"]
    assert calls[-1] == 2                  # only the no-feedforward pair was run again


def test_training_data_of_the_fused_engine_equals_the_reference_engines():
    """The PD data on the flexible arm (one mode, the default EXP4) logged by the fused loop
    against the reference runner: angles and voltages within the engines' 1e-9 (here, as
    logged from encoder counts, to the bit), and the parallel collection equal to the serial
    one."""
    from viscoarm.studies.generalisation import excitation_trajectories
    from viscoarm.studies.training import collect_groups

    p = load_params("paper")
    groups = [(default_trajectory(p), 0), (excitation_trajectories(p, quick=True), 100)]
    ref = collect_groups(p, groups, engine="reference")
    fused = collect_groups(p, groups, n_jobs=2)
    for (dr, rr), (df, rf) in zip(ref, fused):
        assert rr[0].meta["engine"] == "reference" and rf[0].meta["engine"].startswith("fastloop")
        np.testing.assert_allclose(df.X, dr.X, rtol=0, atol=1e-9)
        np.testing.assert_allclose(df.y, dr.y, rtol=0, atol=1e-9)
        for a, b in zip(rr, rf):
            np.testing.assert_allclose(b.q_true, a.q_true, rtol=0, atol=1e-9)
    assert fused[1][0].n_samples == sum(r.t.size for r in fused[1][1])
    (serial, _), = collect_groups(p, groups[1:])
    np.testing.assert_array_equal(serial.X, fused[1][0].X)
