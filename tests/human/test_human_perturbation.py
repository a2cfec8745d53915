"""The simulated perturbation experiment: reproducible, accurate integration, linear regime."""
import dataclasses

import numpy as np

from viscoarm.human import (PerturbationDesign, SensorNoise, load_viscoelasticity,
                            simulate_perturbation)
from viscoarm.human.segments import human_mass_matrix

QUIET = SensorNoise(q=0.0, qd=0.0, qdd=0.0, tau=0.0)
SHORT = PerturbationDesign(duration=2.0)


def test_seeded_and_reproducible():
    a, b = simulate_perturbation(seed=5, design=SHORT), simulate_perturbation(seed=5, design=SHORT)
    c = simulate_perturbation(seed=6, design=SHORT)
    np.testing.assert_array_equal(a.dq, b.dq)
    np.testing.assert_array_equal(a.dtau, b.dtau)
    assert not np.allclose(a.dtau, c.dtau)
    assert a.meta["seed"] == 5 and a.meta["truth"]["R"] == [[15.0, 6.0], [6.0, 16.0]]


def test_integration_converged():
    coarse = simulate_perturbation(seed=1, design=SHORT, noise=QUIET)
    fine = simulate_perturbation(seed=1, design=dataclasses.replace(SHORT, substeps=8), noise=QUIET)
    assert np.max(np.abs(coarse.dq - fine.dq)) < 1e-8 * np.max(np.abs(fine.dq)) + 1e-12
    assert np.max(np.abs(coarse.dqdd - fine.dqdd)) < 1e-6 * np.max(np.abs(fine.dqdd))


def test_small_perturbations_follow_the_linearised_model():
    log = simulate_perturbation(seed=2, design=SHORT, noise=QUIET)
    ve = load_viscoelasticity()
    M = human_mass_matrix(ve.posture, ve.arm)
    np.testing.assert_allclose(log.inertia, M)
    lin = log.dqdd @ M.T + log.dqd @ ve.D.T + log.dq @ ve.R.T
    res = log.dtau - lin
    # nonlinear terms (M(q), Coriolis) are second order: a few % of the torque
    assert np.sqrt(np.mean(res**2)) < 0.03 * np.sqrt(np.mean(log.dtau**2))
    assert 0.005 < np.sqrt(np.mean(log.dq**2)) < 0.05      # perturbations are small, not zero


def test_noise_levels_as_documented():
    noise = SensorNoise()
    quiet = simulate_perturbation(seed=3, design=SHORT, noise=QUIET)
    noisy = simulate_perturbation(seed=3, design=SHORT, noise=noise)
    for attr, sd in (("dq", noise.q), ("dqd", noise.qd), ("dqdd", noise.qdd), ("dtau", noise.tau)):
        d = getattr(noisy, attr) - getattr(quiet, attr)
        assert abs(np.std(d) / sd - 1) < 0.05, attr
