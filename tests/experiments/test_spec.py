"""RunSpec.execute: the fused fast path equals the reference path (runner + SimulatedArm)."""
import numpy as np
import pytest

from viscoarm.experiments.spec import RunSpec, execute, scale_inertia
from viscoarm.experiments.trajectories import default_trajectory
from viscoarm.dynamics import mass_matrix
from viscoarm.params import load_params


@pytest.fixture(scope="module")
def setup():
    p = load_params("paper")
    return p, default_trajectory(p)


@pytest.mark.parametrize("ff,k,mismatch", [("none", None, 1.0), ("mechanical", 0.3, 1.3)])
def test_fast_equals_reference(setup, ff, k, mismatch):
    p, traj = setup
    spec = RunSpec(params=p, traj=traj, feedforward=ff, k=k, seed=7, n_modes=0,
                   plant_params=scale_inertia(p, mismatch))
    fast, ref = execute(spec, fast=True), execute(spec, fast=False)
    np.testing.assert_allclose(fast.q, ref.q, atol=1e-9)
    np.testing.assert_allclose(fast.volts, ref.volts, atol=1e-9)
    np.testing.assert_allclose(fast.rmse(), ref.rmse(), atol=1e-12)


def test_scale_inertia_scales_mass_matrix_exactly(setup):
    p, _ = setup
    q = np.array([[0.3, 1.2], [-0.5, 0.1]])
    np.testing.assert_allclose(mass_matrix(q, scale_inertia(p, 1.3)), 1.3 * mass_matrix(q, p),
                               rtol=1e-12)
