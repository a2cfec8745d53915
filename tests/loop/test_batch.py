"""BatchLoop (N loops, one compiled call per tick) against the fused whole-run loop."""
import numpy as np
import pytest

from viscoarm.control.system import make_controller
from viscoarm.errors import ParameterError
from viscoarm.loop.batch import BatchLoop
from viscoarm.loop.fused import fast_run, pack_controller, pack_plant
from viscoarm.params import load_params
from viscoarm.trajectories import default_trajectory, reach


def _short(p):
    return reach(p, (0.5236, 1.5708), (0.05, 0.03), 0.8, t_hold_before=0.1, t_hold_after=0.3)


@pytest.mark.parametrize("preset,n_modes,integrator,k,structure", [
    ("paper", 0, "rk4", 0.3, "coprime"), ("paper", 0, "rk4", None, "coprime"),
    ("paper", 0, "rk4", 0.3, "both"), ("paper", 1, "ros2", 0.3, "observer"),
    ("flexible", None, "ros2", 0.3, "coprime"), ("flexible", 1, "rk4", 0.5, "coprime"),
    ("paper", 1, "exp4", 0.3, "coprime"), ("flexible", 1, "exp4", 0.3, "both")])
def test_a_zero_residual_slot_is_the_fused_run_bit_for_bit(preset, n_modes, integrator, k,
                                                          structure):
    p = load_params(preset)
    tr = _short(p)
    ctrl = make_controller(p, tr, feedforward="mechanical", k=k, structure=structure)
    run = fast_run(p, ctrl, tr, seed=4, n_modes=n_modes, integrator=integrator)
    plant = pack_plant(p, n_modes=n_modes, integrator=integrator)
    cp = pack_controller(ctrl, tr, describe=False)
    b = BatchLoop(3)
    for i in range(3):
        b.load(i, plant, cp, tr, plant.noise(4 if i != 1 else 5, len(tr.t)))
    q, qd, v = [], [], []
    for _ in range(len(tr.t)):
        q.append(b.q_meas.copy())
        qd.append(b.qd_est.copy())
        b.step("residual", np.zeros((3, 2)))
        v.append(b.volts.copy())
    q, qd, v = (np.array(x) for x in (q, qd, v))
    for i in (0, 2):                       # slots 0 and 2 share the run's noise; 1 does not
        assert np.array_equal(v[:, i], run.volts)
        assert np.array_equal(q[:, i], run.q)
        assert np.array_equal(qd[:, i], run.qd_est)
    assert not np.array_equal(q[:, 1], run.q)
    assert np.all(b.tick == len(tr.t))
    b.step("residual", np.zeros((3, 2)))    # a used-up slot does not advance
    assert np.all(b.tick == len(tr.t)) and np.all(b.volts == 0)


def test_modes_act_as_documented():
    p = load_params("paper").replace(**{"arm.n_modes": 0})
    tr = _short(p)
    ctrl = make_controller(p, tr, feedforward="none", k=None)
    plant = pack_plant(p)
    cp = pack_controller(ctrl, tr, describe=False)
    b = BatchLoop(2)
    for i in range(2):
        b.load(i, plant, cp, tr, plant.noise(0, len(tr.t)))
    for _ in range(30):                      # let the reference and the error build up
        b.step("residual", np.zeros((2, 2)))
    ref = b.volts.copy()
    st = b._a["ST"].copy(), b.state.copy()
    b.step("volts", np.array([[1.5, -0.5], [0.0, 0.0]]))
    assert np.array_equal(b.volts, [[1.5, -0.5], [0.0, 0.0]])
    b._a["ST"][:], b.state[:] = st
    b.step("residual", np.array([[0.2, 0.0], [0.0, 0.0]]))
    r1 = b.volts.copy()
    b._a["ST"][:], b.state[:] = st
    b.step("residual", np.zeros((2, 2)))
    r0 = b.volts.copy()
    assert r1[0, 0] == pytest.approx(r0[0, 0] + 0.2) and r1[1, 0] == r0[1, 0]
    b._a["ST"][:], b.state[:] = st
    b.step("impedance", np.array([[2.0, 2.0], [1.0, 1.0]]))
    assert b.volts[0] == pytest.approx(2.0 * r0[0], rel=1e-12)     # no feedforward, no operator
    assert np.array_equal(b.volts[1], r0[1])
    assert ref.shape == (2, 2)


def test_load_many_is_load_slot_by_slot():
    p = load_params("paper").replace(**{"arm.n_modes": 0})
    trs = [reach(p, (0.5236, 1.5708), d, 0.8, t_hold_before=0.1, t_hold_after=0.3)
           for d in ((0.05, 0.03), (-0.02, 0.04))]
    ctrl = make_controller(p, trs[0], feedforward="mechanical", k=0.3)
    cp = pack_controller(ctrl, trs[0], describe=False)
    plant = pack_plant(p)
    n = len(trs[0].t)
    a, b = BatchLoop(2), BatchLoop(2)
    plans = np.stack([ctrl.feedforward.plan(t) for t in trs])
    noise = np.stack([plant.noise(s, n) for s in (1, 2)])
    for i, t in enumerate(trs):
        import dataclasses
        a.load(i, plant, dataclasses.replace(cp, plan=plans[i]), t, noise[i])
    b.load_many([0, 1], plant, cp, plans, np.stack([t.q for t in trs]),
                np.stack([t.qd for t in trs]), noise)
    for _ in range(n):
        a.step("residual", np.zeros((2, 2)))
        b.step("residual", np.zeros((2, 2)))
        assert np.array_equal(a.volts, b.volts) and np.array_equal(a.q_meas, b.q_meas)


def test_bad_use_is_a_one_line_error():
    b = BatchLoop(1)
    with pytest.raises(ParameterError, match="load"):
        b.step("residual", np.zeros((1, 2)))
    with pytest.raises(ParameterError, match="n_slots"):
        BatchLoop(0)
    p = load_params("paper").replace(**{"arm.n_modes": 0})
    tr = default_trajectory(p)
    plant = pack_plant(p)
    cp = pack_controller(make_controller(p, tr), tr, describe=False)
    with pytest.raises(ParameterError, match="noise"):
        b.load(0, plant, cp, tr, np.zeros((3, 2)))
    b.load(0, plant, cp, tr, plant.noise(0, len(tr.t)))
    with pytest.raises(ParameterError, match="mode"):
        b.step("torque", np.zeros((1, 2)))
