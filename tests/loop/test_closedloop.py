"""The closed-loop runner with a tiny PD controller on the simulated arm; Run I/O; metrics."""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import pytest

from viscoarm.dynamics import inverse_dynamics
from viscoarm.equipment import chain, counts_to_angle
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.errors import InputFileError
from viscoarm.loop.reference import run_closed_loop
from viscoarm.loop.metrics import quantisation_floor, rmse, tracking_metrics
from viscoarm.loop.run import Run
from viscoarm.dynamics import forward_kinematics
from viscoarm.params import load_params

P = load_params("paper")
DT = P.sample_time
KP = np.array([4.0, 0.2])       # N m/rad: about 3 Hz closed-loop bandwidth on each joint
KD = np.array([0.25, 0.012])    # N m s/rad: about 0.6-0.8 damping ratio


@dataclass
class Ref:
    """Duck-typed trajectory: joint min-jerk move of ``dq`` in ``T`` s after a 0.2 s hold."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    hand: np.ndarray
    name: str = "test-move"
    meta: dict = field(default_factory=dict)


def make_ref(q0=(0.5, 1.5), dq=(0.2, -0.3), T=1.0, hold=(0.2, 0.8)):
    t = np.arange(int(round((hold[0] + T + hold[1]) / DT)) + 1) * DT
    s = np.clip((t - hold[0]) / T, 0, 1)[:, None]
    dq = np.asarray(dq)
    q = np.asarray(q0) + dq * (10 * s**3 - 15 * s**4 + 6 * s**5)
    qd = dq * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    qdd = dq * (60 * s - 180 * s**2 + 120 * s**3) / T**2
    return Ref(t, q, qd, qdd, forward_kinematics(q, P), meta={"t_move": [hold[0], hold[0] + T]})


class PD:
    """tau = KP e + KD ed with ed from an RC-filtered encoder difference; volts through the
    known chain v = tau / (Kt servo_gain buffer_gain)."""

    label = "pd-test"

    def __init__(self, ref, params, kp=KP, kd=KD, fc=10.0):
        eq = params.equipment
        self.ref, self.kp, self.kd = ref, kp, kd
        self.gain = np.array(eq.Kt) * np.array(eq.servo_gain) * np.array(eq.buffer_gain)
        self.alpha = DT / (1 / (2 * np.pi * fc) + DT)
        self.params = params

    def reset(self, q0):
        self.q_prev = np.asarray(q0, float)
        self.qd = np.zeros(2)

    def step(self, k, q):
        self.qd = self.qd + self.alpha * ((q - self.q_prev) / DT - self.qd)
        self.q_prev = q
        tau = self.kp * (self.ref.q[k] - q) + self.kd * (self.ref.qd[k] - self.qd)
        v = tau / self.gain
        return v, {"feedback": v, "qd_est": self.qd.copy()}


@pytest.fixture(scope="module")
def pd_run():
    ref = make_ref()
    return ref, run_closed_loop(SimulatedArm(P, n_modes=0), PD(ref, P), ref, params=P, seed=3)


def test_pd_tracks_within_the_quasi_static_bound(pd_run):
    """A stiff, well-damped PD lags the reference by about the torque it must produce divided by
    its stiffness. Bound per joint: max over the move of (|M qdd + c + B qd| + dead-zone torque
    + Coulomb) / KP, which the RMSE must stay below; and it must beat no control at all."""
    ref, run = pd_run
    eq = P.equipment
    need = np.abs(inverse_dynamics(ref.q, ref.qd, ref.qdd, P)) + np.array([P.arm.B1, P.arm.B2]) \
        * np.abs(ref.qd)
    dz = np.array(eq.Kt) * np.array(eq.servo_gain) * np.array(eq.deadzone_right)
    bound = (need.max(axis=0) + dz + np.array(eq.coulomb)) / KP
    err = run.rmse()
    assert np.all(err < bound), (err, bound)
    assert np.all(err > quantisation_floor(run.meta["counts_per_rev"]))      # encoders limit
    no_control = rmse(ref.q, np.broadcast_to(ref.q[0], ref.q.shape))
    assert np.all(err < 0.15 * no_control), (err, no_control)
    # at the end of the hold the arm sits near the target: within the dead-zone band / KP
    # (mean over the last 0.5 s, so that the encoder noise averages out)
    final = np.abs(tracking_metrics(run)["final_error"])
    assert np.all(final < (dz + np.array(eq.coulomb)) / KP + 2 * np.pi
                  / np.array(eq.encoder_counts))


def test_runner_bookkeeping(pd_run):
    ref, run = pd_run
    n = len(ref.t)
    assert run.q.shape == run.volts.shape == run.tau.shape == (n, 2)
    np.testing.assert_array_equal(run.q, counts_to_angle(run.counts, (16384, 4096)))
    # tau[k] is the torque the chain makes of volts[k], held over sample k
    _, tau, _ = chain.motor_torque(run.volts, P.equipment)
    np.testing.assert_allclose(run.tau, tau, rtol=1e-15)
    np.testing.assert_array_equal(run.parts["feedback"], run.volts)
    np.testing.assert_array_equal(run.ref, ref.q)
    # measured angles are the true ones plus edge noise, quantised by the encoders:
    # q - q_true in counts = rint(c + n) - c, std sqrt(sigma^2 + 1/12) for uniform fractions
    cpr = np.array(P.equipment.encoder_counts)
    sigma = np.array(P.equipment.encoder_noise)
    dev = (run.q - run.q_true) * cpr / (2 * np.pi)
    assert np.all(np.abs(dev) <= 0.5 + 5 * sigma + 1e-9)
    moving = (run.t > 0.25) & (run.t < 1.15)            # count fractions spread uniformly
    np.testing.assert_allclose(dev[moving].std(axis=0), np.sqrt(sigma**2 + 1 / 12), rtol=0.25)
    assert run.meta["seed"] == 3 and run.meta["label"] == "pd-test"
    assert run.meta["params"]["arm"]["EI2"] == 359.0
    np.testing.assert_allclose(run.hand, forward_kinematics(run.q, P))


def test_same_seed_same_run(pd_run):
    ref, run = pd_run
    again = run_closed_loop(SimulatedArm(P, n_modes=0), PD(ref, P), ref, params=P, seed=3)
    np.testing.assert_array_equal(again.q, run.q)
    np.testing.assert_array_equal(again.volts, run.volts)
    other = run_closed_loop(SimulatedArm(P, n_modes=0), PD(ref, P), ref, params=P, seed=4)
    assert not np.array_equal(other.counts, run.counts)


def test_run_save_load_round_trip(pd_run, tmp_path):
    _, run = pd_run
    csv_path, json_path = run.save(tmp_path / "out" / "pd")
    assert csv_path.name == "pd.csv" and json_path.name == "pd.json"
    assert not [p for p in csv_path.parent.iterdir() if p.name.startswith(".")]   # no temp left
    back = Run.load(tmp_path / "out" / "pd.csv")
    for name in ("t", "ref", "ref_qd", "q", "q_true", "qd_est", "volts", "tau", "hand",
                 "hand_ref", "status", "counts"):
        np.testing.assert_array_equal(getattr(back, name), getattr(run, name), err_msg=name)
    assert back.counts.dtype == np.int64
    assert set(back.parts) == set(run.parts)
    np.testing.assert_array_equal(back.parts["feedback"], run.parts["feedback"])
    meta = json.loads(json_path.read_text())
    assert meta["version"] and meta["seed"] == 3 and meta["params"]["name"] == "paper"
    assert meta["rmse"] == run.rmse().tolist()
    for k, v in run.meta.items():
        assert back.meta[k] == v, k
    header = csv_path.read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "ref1", "ref2"] and "counts1" in header and "tau2" in header
    with pytest.raises(InputFileError, match="expected readable"):
        Run.load(tmp_path / "missing")


def test_csv_text_is_what_the_csv_module_writes(pd_run):
    """The joined repr() rows against csv.writer row by row (the obvious reference), with a
    non-finite value among them."""
    import csv
    import dataclasses
    import io

    _, run = pd_run
    volts = run.volts.copy()
    volts[5] = [np.nan, np.inf]
    run = dataclasses.replace(run, volts=volts)
    cols = run._columns()
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols.keys())
    for row in np.column_stack([np.asarray(v, float) for v in cols.values()]):
        w.writerow([repr(float(x)) for x in row])
    assert run.to_csv_text() == buf.getvalue()


def test_metrics(pd_run):
    _, run = pd_run
    m = tracking_metrics(run)
    assert {"rmse", "max_abs_error", "rmse_move", "final_error", "quantisation_floor",
            "rmse_over_floor", "settling_time"} <= set(m)
    np.testing.assert_allclose(m["rmse"], run.rmse())
    assert all(a >= b for a, b in zip(m["max_abs_error"], m["rmse"]))
    assert np.all(np.isfinite(m["settling_time"]) | np.isnan(m["settling_time"]))
    json.dumps(m)                                     # plain floats and lists
    np.testing.assert_allclose(m["quantisation_floor"], quantisation_floor((16384, 4096)))


def test_quantisation_floor_values():
    floor = quantisation_floor((16384, 4096))
    np.testing.assert_allclose(floor, 2 * np.pi / np.array([16384, 4096]) / np.sqrt(12))
    assert float(f"{floor[0]:.1e}") == 1.1e-4 and float(f"{floor[1]:.1e}") == 4.4e-4
    # an ideal tracker seen through the encoders: RMSE -> LSB / sqrt(12)
    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, (200000, 2))
    seen = counts_to_angle(chain.encoder_counts(q, P.equipment), (16384, 4096))
    np.testing.assert_allclose(rmse(q, seen), floor, rtol=0.01)


def test_settling_time():
    from viscoarm.loop.metrics import settling_time
    t = np.arange(0, 2.001, 0.01)
    e = np.column_stack([np.exp(-5 * t), np.where(t < 1.5, 1.0, 0.0)])
    st = settling_time(t, e, 0.5, [0.01, 0.01])
    np.testing.assert_allclose(st[0], np.log(100) / 5 - 0.5, atol=0.011)
    np.testing.assert_allclose(st[1], 1.0, atol=0.011)
