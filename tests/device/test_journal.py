"""Per-run persistence of device runs (viscoarm.loop.journal)."""
import numpy as np

import viscoarm as va
from viscoarm.loop.journal import RunJournal, fingerprint
from viscoarm.loop.run import Run

P = va.load_params("paper").replace(**{"arm.n_modes": 0})
TRAJ = va.default_trajectory(P)


def _runs(n):
    out = []
    for i in range(n):
        ctrl = va.make_controller(P, TRAJ, feedforward="mechanical" if i % 2 else "none")
        out.append((ctrl, va.simulate(P, ctrl, TRAJ, seed=i)))
    return out


def test_runs_are_kept_in_order_and_replayed_bit_for_bit(tmp_path):
    runs = _runs(3)
    j = RunJournal(tmp_path / "j")
    got = [j.run(fingerprint(c, TRAJ, seed=i), lambda r=r: r) for i, (c, r) in enumerate(runs)]
    assert j.measured == 3 and j.replayed == 0
    for (_, r), g in zip(runs, got):              # what the study gets went through the file
        assert np.array_equal(r.q, g.q) and np.array_equal(r.volts, g.volts)
    again = RunJournal(tmp_path / "j")            # the study computed again: nothing measured

    def boom():
        raise AssertionError("measured again")
    kept = [again.run(fingerprint(c, TRAJ, seed=i), boom) for i, (c, _) in enumerate(runs)]
    assert again.replayed == 3
    for g, k in zip(got, kept):
        assert np.array_equal(g.q, k.q) and g.meta == k.meta


def test_another_run_or_a_damaged_file_is_measured_and_what_follows_discarded(tmp_path):
    runs = _runs(3)
    j = RunJournal(tmp_path / "j")
    for i, (c, r) in enumerate(runs):
        j.run(fingerprint(c, TRAJ, seed=i), lambda r=r: r)
    # run 2 asked for with another seed: measured; run 3 is then not taken from the journal
    j2 = RunJournal(tmp_path / "j")
    calls = []

    def measure(r):
        calls.append(r)
        return r
    j2.run(fingerprint(runs[0][0], TRAJ, seed=0), lambda: measure(runs[0][1]))
    j2.run(fingerprint(runs[1][0], TRAJ, seed=99), lambda: measure(runs[1][1]))
    j2.run(fingerprint(runs[2][0], TRAJ, seed=2), lambda: measure(runs[2][1]))
    assert j2.replayed == 1 and len(calls) == 2
    # a changed byte in a kept run: measured again
    csv = tmp_path / "j" / "run-00001.csv"
    csv.write_text(csv.read_text().replace("0.", "1.", 1))
    j3 = RunJournal(tmp_path / "j")
    j3.run(fingerprint(runs[0][0], TRAJ, seed=0), lambda: measure(runs[0][1]))
    assert j3.replayed == 0 and len(calls) == 3
    assert isinstance(Run.load(tmp_path / "j" / "run-00001"), Run)


def test_fingerprint_sees_the_feedforward_plan_and_the_seed():
    a = va.make_controller(P, TRAJ, feedforward="none")
    b = va.make_controller(P, TRAJ, feedforward="mechanical")
    assert fingerprint(a, TRAJ, seed=0) == fingerprint(a, TRAJ, seed=0)
    assert fingerprint(a, TRAJ, seed=0) != fingerprint(b, TRAJ, seed=0)
    assert fingerprint(a, TRAJ, seed=0) != fingerprint(a, TRAJ, seed=1)
    assert fingerprint(a, TRAJ, seed=0, label="x") != fingerprint(a, TRAJ, seed=0)
