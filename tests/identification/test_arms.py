"""What the identification must show on arms it is not told about (conftest.HIDDEN)."""
from __future__ import annotations

import numpy as np
import pytest

import viscoarm as va
from viscoarm.control.system import DEFAULT_K
from viscoarm.dynamics.flexible import FlexibleModel
from viscoarm.dynamics.modes import modal_data
from viscoarm.identification.regressor import VoltageModel

from identification_arms import KINDS, P

POSTURES = np.linspace(-2.5, 2.5, 11)          # elbow angles across the workspace [rad]


@pytest.mark.parametrize("kind", KINDS)
def test_dead_zone_breaks_within_30_mV(identified, kind):
    H, ident, _ = identified(kind)
    est, true = ident.params.equipment, H.equipment
    for f in ("deadzone_right", "deadzone_left"):
        err = np.abs(np.subtract(getattr(est, f), getattr(true, f)))
        assert np.all(err <= 0.03), (f, err)


@pytest.mark.parametrize("kind", KINDS)
def test_voltage_level_mass_matrix_within_5_percent_across_the_workspace(identified, kind):
    """Each joint's row of M / gain, from the written preset (so through the mapping back to
    physical fields), against the hidden arm's, at elbow angles from -2.5 to 2.5 rad."""
    H, ident, _ = identified(kind)
    est = VoltageModel.from_params(ident.params).voltage_mass_matrix(POSTURES)
    true = VoltageModel.from_params(H).voltage_mass_matrix(POSTURES)
    rel = np.linalg.norm(est - true, axis=-1) / np.linalg.norm(true, axis=-1)
    assert rel.max() <= 0.05, rel.max(axis=0)


@pytest.mark.parametrize("kind", KINDS)
def test_friction_in_voltage_units(identified, kind):
    H, ident, _ = identified(kind)
    est, true = VoltageModel.from_params(ident.params), VoltageModel.from_params(H)
    visc = np.abs(est.viscous / true.viscous - 1)
    coul = np.abs(est.coulomb / true.coulomb - 1)
    assert np.all(visc <= 0.20), visc
    assert np.all(coul <= 0.30), coul


@pytest.mark.parametrize("kind", KINDS)
def test_free_run_validation_on_unseen_excitation(identified, kind):
    _, ident, _ = identified(kind)
    v = ident.validation
    assert v.n_windows >= 5
    assert np.all(v.nrmse <= 0.10), v.nrmse


@pytest.mark.parametrize("kind", KINDS)
def test_encoder_noise(identified, kind):
    H, ident, _ = identified(kind)
    assert ident.noise.method == "rest"
    err = np.abs(ident.noise.std - np.asarray(H.equipment.encoder_noise))
    assert np.all(err <= 4 * ident.noise.std_error + 0.02), (ident.noise.std, ident.noise.std_error)


def test_the_soft_link_mode_is_identified(identified):
    H, ident, _ = identified("soft")
    m = ident.mode
    assert m.identified, m.statement
    free_true = FlexibleModel(H).highest_frequency(1.3) / (2 * np.pi)
    clamped_true = modal_data(H.arm).clamped_frequencies()[0] / (2 * np.pi)
    assert abs(m.free_hz / free_true - 1) <= 0.05, (m.free_hz, free_true)
    assert abs(m.clamped_hz / clamped_true - 1) <= 0.10, (m.clamped_hz, clamped_true)
    assert ident.params.arm.n_modes == 1 and ident.params.arm.EI2 == pytest.approx(m.EI2)


@pytest.mark.parametrize("kind", ["heavy", "light"])
def test_a_stiff_link_is_reported_not_observable(identified, kind):
    _, ident, _ = identified(kind)
    m = ident.mode
    assert not m.identified
    assert "Nyquist" in m.statement and "not observable" in m.statement
    assert ident.params.arm.EI2 == P.arm.EI2 and ident.params.arm.C1 == P.arm.C1


def _mechanical_rmse(plant, model):
    """RMSE per link [rad] of ``viscoarm run --feedforward mechanical`` (default k) with the
    controller built on ``model``, the plant being ``plant`` (in process, the engine chooser)."""
    traj = va.default_trajectory(P)
    ctrl = va.make_controller(model, traj, feedforward="mechanical", k=DEFAULT_K)
    return va.simulate(plant, ctrl, traj, seed=3).rmse()


@pytest.mark.parametrize("kind", ["heavy", "soft"])
def test_identified_preset_beats_the_paper_preset_with_the_mechanical_feedforward(identified,
                                                                                  kind):
    """``viscoarm run --preset my_arm.toml --feedforward mechanical`` beats the same run with
    ``--preset paper`` on both links, the plant being the hidden arm."""
    H, ident, _ = identified(kind)
    mine, paper = _mechanical_rmse(H, ident.params), _mechanical_rmse(H, P)
    assert np.all(mine < paper), (mine, paper)


def test_on_the_light_arm_the_identified_preset_does_as_well_as_the_truth(identified):
    """On the lighter arm with +20 % gains the paper preset's mechanical feedforward wins even
    against the arm's true parameters (it ignores the dead zone, and the paper preset's larger
    inertia and smaller gain ask for more voltage, which the dead zone swallows less): the
    identified preset cannot beat it there, and does as well as knowing the arm exactly."""
    H, ident, _ = identified("light")
    mine, truth, paper = (_mechanical_rmse(H, m) for m in (ident.params, H, P))
    assert np.all(truth > paper)                     # the controller's property, not ours
    assert np.all(np.abs(mine / truth - 1) <= 0.1), (mine, truth)
