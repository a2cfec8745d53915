"""ControlSystem and make_controller, alone and in a tiny closed loop on the nominal plant."""
import json

import numpy as np
import pytest

from viscoarm.control.feedback import PDFeedback, ViscoelasticFeedback, torque_to_volts
from viscoarm.control.feedforward import MechanicalFeedforward, NoFeedforward
from viscoarm.control.system import ControlSystem, make_controller
from viscoarm.dynamics import nominal_model
from viscoarm.equipment.nominal_plant import NominalPlantEquipment
from viscoarm.equipment.protocol import counts_to_angle
from viscoarm.errors import ParameterError
from viscoarm.trajectories import default_trajectory
from viscoarm.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params("paper")


@pytest.fixture(scope="module")
def traj(params):
    return default_trajectory(params)


def run(device, controller, traj):
    """The runner's loop: read -> angles -> step -> write -> wait_until((k+1) dt)."""
    reading = device.reset(q0=traj.q[0], seed=0)
    controller.reset(traj.q[0])
    n = traj.n_steps
    q_true = np.zeros((n, 2))
    volts = np.zeros((n, 2))
    parts = {"feedback": np.zeros((n, 2)), "feedforward": np.zeros((n, 2)),
             "operator": np.zeros((n, 2))}
    for k in range(n):
        if k:
            reading = device.read()
        q_true[k] = reading.info["q_true"]
        v, p = controller.step(k, counts_to_angle(reading.counts, device.counts_per_rev))
        for name in parts:
            parts[name][k] = p[name]
        volts[k] = v
        device.write(v)
        device.wait_until((k + 1) * traj.dt)
    return q_true, volts, parts


def rmse(q, traj):
    return np.sqrt(((q - traj.q) ** 2).mean(0))


def test_step_parts_and_sum(params, traj):
    cs = make_controller(params, traj, feedforward="mechanical", k=0.5)
    cs.reset(traj.q[0])
    rng = np.random.default_rng(0)
    for k in range(5):
        q = traj.q[k] + rng.normal(0, 1e-3, 2)
        v, p = cs.step(k, q)
        assert set(p) == {"feedback", "feedforward", "operator", "q_est", "qd_est"}
        assert all(np.shape(x) == (2,) for x in p.values())
        np.testing.assert_allclose(v, p["feedback"] + p["feedforward"] + p["operator"],
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(p["q_est"], q)
    # feedback volts are C(e) through the chain
    cs2 = make_controller(params, traj)
    cs2.reset(traj.q[0])
    e = np.array([0.01, -0.02])
    v, p = cs2.step(0, traj.q[0] - e)
    qd_est = p["qd_est"]
    tau = cs2.feedback.torque(e, traj.qd[0] - qd_est)
    np.testing.assert_allclose(p["feedback"], torque_to_volts(tau, params), rtol=1e-12)
    assert not p["feedforward"].any() and not p["operator"].any()


def test_clip_and_errors(params, traj):
    cs = ControlSystem(params, traj, feedback=PDFeedback([100.0, 100.0], [0, 0]),
                       feedforward=NoFeedforward(), volt_limit=2.0)
    with pytest.raises(ParameterError, match="reset"):
        cs.step(0, traj.q[0])
    cs.reset(traj.q[0])
    v, p = cs.step(0, traj.q[0] - 0.5)
    np.testing.assert_array_equal(v, [2.0, 2.0])
    assert np.all(p["feedback"] > 2.0)
    with pytest.raises(ParameterError, match="k: expected a tick index"):
        cs.step(traj.n_steps, traj.q[0])
    with pytest.raises(ParameterError, match="feedback"):
        ControlSystem(params, traj, feedback=None, feedforward=NoFeedforward())
    with pytest.raises(ParameterError, match="feedforward"):
        make_controller(params, traj, feedforward="svr")
    with pytest.raises(ParameterError, match="feedback"):
        make_controller(params, traj, feedback="hinf")
    with pytest.raises(ParameterError, match="k: expected"):
        make_controller(params, traj, k=1.5)


def test_factory_defaults(params, traj):
    from viscoarm.human import default_gains
    R, D = default_gains(params)
    cs = make_controller(params, traj)
    assert isinstance(cs.feedback, ViscoelasticFeedback) and cs.operator is None
    np.testing.assert_array_equal(cs.feedback.R, R)
    np.testing.assert_array_equal(cs.feedback.D, D)
    np.testing.assert_allclose(R, [[0.49, 0.093], [0.093, 0.117]], atol=6e-3)   # REFERENCE s. 7
    pd = make_controller(params, traj, feedback="pd")
    np.testing.assert_array_equal(pd.feedback.Kp, np.diag(R))
    np.testing.assert_array_equal(pd.feedback.Kd, np.diag(D))
    op = make_controller(params, traj, feedforward="mechanical", k=0.4, structure="both")
    assert isinstance(op.feedforward, MechanicalFeedforward)
    assert op.operator.k == 0.4 and op.operator.structure == "both"
    assert op.label == "viscoelastic+ff:mechanical+op:both(k=0.4)"
    d = json.loads(json.dumps(op.describe()))
    assert d["operator"]["k_crit"] == pytest.approx(0.683, abs=1e-3)
    assert d["gains_source"] == "viscoarm.human.default_gains"


def test_tracking_on_nominal_plant(params, traj):
    """Viscoelastic feedback alone tracks with bounded error and settles; the model
    feedforward (the plant's own model) cuts the error several-fold."""
    dev = NominalPlantEquipment(params)
    q_fb, v_fb, _ = run(dev, make_controller(params, traj), traj)
    ff = MechanicalFeedforward(params, nominal=nominal_model(params))
    q_ff, _, _ = run(dev, make_controller(params, traj, feedforward=ff), traj)
    e_fb = np.abs(q_fb - traj.q)
    assert e_fb.max() < 0.03                               # rad, bounded
    assert e_fb[traj.t > 5.0].max() < 1e-3                 # settled 2.5 s after the move
    assert np.all(rmse(q_ff, traj) < rmse(q_fb, traj) / 3)
    assert np.abs(v_fb).max() < 2.0                        # a few volts at most


def test_observer_loop_is_transparent_in_closed_loop(params, traj):
    """Eq. 54 with S P_hat = I realised exactly: on the nominal plant the operator loop
    changes nothing (to rounding), with and without feedforward."""
    dev = NominalPlantEquipment(params)
    for ff in ("none", "mechanical"):
        q0, v0, _ = run(dev, make_controller(params, traj, feedforward=ff), traj)
        q1, v1, parts = run(dev, make_controller(params, traj, feedforward=ff, k=0.5,
                                                 structure="observer"), traj)
        assert np.abs(q1 - q0).max() < 1e-9
        assert np.abs(parts["operator"]).max() < 1e-6      # V
        np.testing.assert_allclose(v1, v0, atol=1e-6)


def test_coprime_loop_nearly_transparent_on_nominal_plant(params, traj):
    """Figure 9b loop on the nominal plant: y = N_hat M^-1 r with M ~ I, so the run stays
    close to the run without operator (difference well below the tracking error)."""
    dev = NominalPlantEquipment(params)
    q0, _, _ = run(dev, make_controller(params, traj), traj)
    q1, _, _ = run(dev, make_controller(params, traj, k=0.5), traj)
    assert np.abs(q1 - q0).max() < 0.1 * np.abs(q0 - traj.q).max()


@pytest.mark.parametrize("structure, bound", [("coprime", 0.75), ("observer", 0.5),
                                               ("both", 0.45)])
def test_operator_reduces_error_under_inertia_mismatch(params, traj, structure, bound):
    """Plant 30 % heavier than the nominal model (decoupled, quantised encoders), the
    paper's mechanical-model feedforward (rigid model of the preset): the operator loop
    lowers the RMSE on both links. Measured (rad): none 3.8e-3 / 4.0e-3; coprime k = 0.5
    2.4e-3 / 2.5e-3; observer 1.7e-3 / 1.6e-3; both 1.4e-3 / 1.4e-3."""
    nm = nominal_model(params)
    dev = NominalPlantEquipment(params, nominal=nm.scaled(1.3), encoders="quantised")
    q0, _, _ = run(dev, make_controller(params, traj, feedforward="mechanical"), traj)
    q1, _, _ = run(dev, make_controller(params, traj, feedforward="mechanical", k=0.5,
                                        structure=structure), traj)
    assert np.all(rmse(q1, traj) < bound * rmse(q0, traj))


def test_where_the_coprime_loop_does_not_help(params, traj):
    """A plant 30 % *lighter* than the model moves the coprime loop towards its stability
    limit (the effective k of M = (1-k) + k S P_true rises from 0.5 to 0.59, k_crit = 0.68):
    at k = 0.5 the elbow error grows (measured 1.0e-3 -> 7.1e-3 rad), while k = 0.3 still
    helps and the observer structure stays near the nominal-plant result."""
    nm = nominal_model(params)
    dev = NominalPlantEquipment(params, nominal=nm.scaled(0.7), encoders="quantised")
    q0, _, _ = run(dev, make_controller(params, traj, feedforward="mechanical"), traj)
    q5, _, _ = run(dev, make_controller(params, traj, feedforward="mechanical", k=0.5), traj)
    q3, _, _ = run(dev, make_controller(params, traj, feedforward="mechanical", k=0.3), traj)
    assert rmse(q5, traj)[1] > 3 * rmse(q0, traj)[1]
    assert np.all(rmse(q3, traj) < rmse(q0, traj))
