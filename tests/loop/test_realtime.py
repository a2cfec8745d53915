"""Paced real-time loop: same numbers as simulated time, miss policy, logs, and the real path
over UDP to ``viscoarm device-sim`` (a separate process, wall clock)."""
import importlib
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from viscoarm.control.feedback import torque_to_volts
from viscoarm.control.velocity import VelocityEstimator
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.equipment.supervisor import SafetyLimits
from viscoarm.errors import ParameterError, SafetyFault
from viscoarm.loop.reference import run_closed_loop
from viscoarm.loop.realtime import (raise_if_faulted, replay_timing, run_on_device,
                                           run_realtime, timing_stats)
from viscoarm.loop.ticklog import read_ticklog
from viscoarm.trajectories import Q_START, reach
from viscoarm.params import load_params

P = load_params("paper")
SimulatedArm(P).wait_until(1e-3)         # load the compiled integrator before any timed run
TRAJ = reach(P, Q_START, (0.04, 0.04), 0.5, t_hold_before=0.1, t_hold_after=0.2)   # 0.8 s
LSB = 2 * np.pi / np.asarray(P.equipment.encoder_counts, float)


@pytest.fixture(autouse=True)
def _loopback_only(monkeypatch):
    monkeypatch.setenv("VISCOARM_LOOPBACK_ONLY", "1")


class VirtualClock:
    """Host time for the loop that moves only when it sleeps (plus a 50 us overshoot), reads the
    clock (1 us per reading) or a controller computes: the loop's logic without the machine's
    load. Use as ``run_realtime(..., clock=vc, sleep=vc.sleep)``."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        self.now += 1e-6
        return self.now

    def sleep(self, d):
        self.now += max(d, 0.0) + 50e-6


class PD:
    label = "pd-test"

    def __init__(self, traj, slow_ticks=(), slow_s=0.0, fail_at=None, clock=None):
        self.traj, self.vel = traj, VelocityEstimator(traj.dt)
        self.slow_ticks, self.slow_s, self.fail_at = set(slow_ticks), slow_s, fail_at
        self.clock = clock

    def reset(self, q0):
        self.vel.reset(q0)

    def step(self, k, q):
        if k in self.slow_ticks:            # this tick's computation takes slow_s
            self.clock.now += self.slow_s
        if k == self.fail_at:
            raise ZeroDivisionError("controller bug")
        qd = self.vel.update(q)
        u = torque_to_volts(np.array([0.5, 0.1]) * (self.traj.q[k] - q)
                            + np.array([0.05, 0.01]) * (self.traj.qd[k] - qd), P)
        return u, {"feedback": u, "qd_est": qd}


class Recorder:
    """In-process device wrapper that records what reached the device."""

    def __init__(self, inner):
        self.inner, self.counts_per_rev, self.writes = inner, inner.counts_per_rev, []

    def reset(self, **kw):
        return self.inner.reset(**kw)

    def read(self):
        return self.inner.read()

    def write(self, v):
        self.writes.append((self.inner.t, np.array(v, float)))
        self.inner.write(v)

    def wait_until(self, t):
        self.inner.wait_until(t)

    @property
    def t(self):
        return self.inner.t

    def close(self):
        pass


def vc_run(dev, ctrl_kw=None, **kw):
    vc = VirtualClock()
    ctrl = PD(TRAJ, clock=vc, **(ctrl_kw or {}))
    return run_realtime(dev, ctrl, TRAJ, params=P, clock=vc, sleep=vc.sleep, **kw), vc


def test_realtime_in_process_is_the_simulated_time_run(tmp_path):
    ref = run_closed_loop(SimulatedArm(P, seed=4), PD(TRAJ), TRAJ, seed=4)
    run, vc = vc_run(SimulatedArm(P, seed=4), seed=4, log=tmp_path / "rt.jsonl")
    assert np.array_equal(run.q, ref.q) and np.array_equal(run.volts, ref.volts)
    assert np.array_equal(run.q_true, ref.q_true)
    assert vc.now >= TRAJ.t[-1]                                # paced by the (virtual) clock
    st = run.meta["realtime"]
    assert st["n_ticks"] == len(TRAJ.t) and st["period_s"] == 0.01
    lat = np.array(run.meta["timing"]["lateness"])
    assert np.all(lat >= 0) and st["lateness_max_s"] == lat.max()
    assert run.meta["exit_code"] == 0 and run.faults == []
    log = read_ticklog(tmp_path / "rt.jsonl")
    assert log.complete and log.meta["label"] == "pd-test" and log.meta["period_s"] == 0.01
    assert np.array_equal(log.column("q"), run.q) and np.array_equal(log.column("volts"), run.volts)
    assert [t["k"] for t in log.ticks] == list(range(len(TRAJ.t)))
    assert log.end["timing"]["misses"] == st["misses"] == 0
    assert st["lateness_max_s"] < 1e-4                         # 50 us overshoot + clock reads


def test_real_clock_paces_the_loop():
    t0 = time.perf_counter()
    run = run_realtime(SimulatedArm(P, seed=4), PD(TRAJ), TRAJ, seed=4, params=P,
                       miss_policy="hold")
    wall = time.perf_counter() - t0
    assert wall >= TRAJ.t[-1] and len(run.t) == len(TRAJ.t)
    assert np.all(np.array(run.meta["timing"]["lateness"]) >= 0)


def test_one_missed_deadline_holds_the_last_command():
    dev = Recorder(SimulatedArm(P, seed=1))
    run, _ = vc_run(dev, dict(slow_ticks=[30], slow_s=0.012))
    miss = np.array(run.meta["timing"]["miss"])
    assert run.faults == [] and np.flatnonzero(miss).tolist() == [30]
    assert np.array_equal(run.volts[30], run.volts[29])        # held
    assert len(dev.writes) == len(TRAJ.t)                      # n - 1 ticks + the final zero
    times = [round(t / 0.01) for t, _ in dev.writes[:-1]]
    assert 30 not in times and times == [k for k in range(len(TRAJ.t)) if k != 30]


def test_two_consecutive_misses_fault_with_zero_voltage(tmp_path):
    dev = Recorder(SimulatedArm(P, seed=1))
    run, _ = vc_run(dev, dict(slow_ticks=[30, 31], slow_s=0.015), log=tmp_path / "rt.jsonl")
    f = run.faults[0]
    assert f["kind"] == "deadline" and "2 consecutive" in f["reason"] and f["tick"] == 31
    assert run.meta["exit_code"] == 3 and len(run.t) == 32
    t_last, v_last = dev.writes[-1]
    assert np.array_equal(v_last, [0, 0]) and t_last == pytest.approx(0.31)   # in tick 31
    log = read_ticklog(tmp_path / "rt.jsonl")
    assert [t["k"] for t in log.ticks] == list(range(32)) and log.faults[0]["kind"] == "deadline"
    assert log.ticks[31]["miss"] and log.ticks[31]["volts"] == [0.0, 0.0]
    with pytest.raises(SafetyFault, match="deadline") as err:
        raise_if_faulted(run)
    assert err.value.exit_code == 3


def test_miss_policies():
    run, _ = vc_run(SimulatedArm(P), dict(slow_ticks=[20], slow_s=0.015), miss_policy="fault")
    assert run.faults[0]["kind"] == "deadline" and run.faults[0]["tick"] == 20
    run, _ = vc_run(SimulatedArm(P), dict(slow_ticks=[20, 21], slow_s=0.015), miss_policy="hold")
    # 2 x 5 ms over budget: ticks 20 and 21 miss, 22 starts a full period late and misses too
    assert run.faults == [] and np.flatnonzero(run.meta["timing"]["miss"]).tolist() == [20, 21, 22]


def test_controller_exception_zeroes_logs_and_reraises(tmp_path):
    dev = Recorder(SimulatedArm(P, seed=1))
    with pytest.raises(ZeroDivisionError):
        vc_run(dev, dict(fail_at=12), log=tmp_path / "rt.jsonl")
    assert np.array_equal(dev.writes[-1][1], [0, 0])
    log = read_ticklog(tmp_path / "rt.jsonl")
    assert len(log.ticks) == 12 and log.faults[0]["kind"] == "controller"
    assert "controller bug" in log.faults[0]["reason"] and log.end["status"] == "fault"


@pytest.mark.parametrize("kw, words", [({"period": 0.02}, "sampling time"),
                                       ({"period": -1}, "period"),
                                       ({"miss_policy": "ignore"}, "miss policy")])
def test_bad_arguments(kw, words):
    with pytest.raises(ParameterError, match=words):
        run_realtime(SimulatedArm(P), PD(TRAJ), TRAJ, **kw)


def test_timing_stats_by_hand():
    st = timing_stats([0, 1e-4, 2e-4, 5e-3], [1e-3] * 4, [False, True, True, False], 0.01)
    assert st["misses"] == 2 and st["max_consecutive_misses"] == 2
    assert st["lateness_max_s"] == 5e-3 and st["lateness_p50_s"] == pytest.approx(1.5e-4)


# ---- over UDP to a separate device process -------------------------------------------------

@pytest.fixture(scope="module")
def device_sim():
    """``viscoarm device-sim`` on a free loopback port (wall clock, like hardware)."""
    rt = ["--rt-priority", str(RT_PRIORITY)] if RT_PRIORITY else []
    proc = subprocess.Popen([sys.executable, "-c", "from viscoarm.cli.main import main; main()",
                             "device-sim", "--port", "0", "--seed", "7", *rt],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        m = re.search(r"udp://127\.0\.0\.1:\d+", line)
        assert m, (line, proc.poll())
        yield m.group(0)
    finally:
        proc.terminate()
        try:
            proc.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()


def on_device_or_skip(*args, **kw):
    """``run_on_device``, or a skip naming what the pre-flight measured when this machine (shared
    with other jobs) cannot hold the period: wall-clock behaviour is not what these tests are
    about when the host is loaded (its refusal is tested with a scripted link below)."""
    try:
        return run_on_device(*args, rt_priority=RT_PRIORITY, **kw)
    except ParameterError as exc:
        if "hold the" not in str(exc):
            raise
        pytest.skip(f"host too loaded for a wall-clock real-time run: {exc}")


def _rt_priority():
    """50 where this process may use SCHED_FIFO (root), else None: a real-time priority on both
    ends is what lets a loaded machine hold the period."""
    from viscoarm.loop.realtime import set_rt_priority
    try:
        set_rt_priority(50)()
        return 50
    except ParameterError:
        return None


RT_PRIORITY = _rt_priority()


def relaxed():
    # this machine is shared with other jobs: latency spikes and deadline misses are not what
    # these tests are about (test_faults.py tests the latency limit, the virtual-clock tests
    # above the miss policy)
    return SafetyLimits.from_params(P, max_latency=0.1)


def test_realtime_over_udp_is_the_simulated_arm_at_the_measured_instants(device_sim, tmp_path):
    """Replaying the measured read/write instants in simulated time reproduces the real-time run
    over the bridge: the device process simulates the arm on the wall clock, nothing else."""
    run = on_device_or_skip(device_sim, PD(TRAJ), TRAJ, log_path=tmp_path / "dev.jsonl",
                            params=P, seed=7, limits=relaxed(), timeout=0.1, miss_policy="hold")
    raise_if_faulted(run)
    assert len(run.t) == len(TRAJ.t) and np.all(np.isnan(run.q_true))   # hardware-like: no truth
    t_read = np.array(run.meta["timing"]["device_t_read"])
    # device time is the device's wall clock, started at reset just before the host's schedule
    assert np.all(np.diff(t_read) > 0) and np.all(t_read >= TRAJ.t)
    q, volts = replay_timing(run, SimulatedArm(P, seed=7), PD(TRAJ), TRAJ, seed=7)
    same = np.all(q == run.q, axis=1)
    assert np.mean(same) >= 0.95 and np.max(np.abs(q - run.q) / LSB) <= 2
    log = read_ticklog(tmp_path / "dev.jsonl")
    assert log.complete and len(log.ticks) == len(TRAJ.t) and log.meta["device_url"] == device_sim
    assert all(0 < t["rtt"] < 0.1 for t in log.ticks)


def test_rmse_realtime_matches_simulated_time(device_sim, tmp_path):
    """The paper's controller (viscoelastic feedback + mechanical feedforward) in real time over
    the bridge tracks as in simulated time. The comparison is timing-sensitive: the device samples
    when the READ arrives, so a loaded host shifts every sample by its I/O latency (1 ms of
    latency moves joint 1's RMSE by 0.2 %, measured; 3 ms of sampling delay under heavy load moved
    joint 2's by -7 %); it is only asserted when the samples were taken on time (p99 of the
    sampling offset below 1 ms)."""
    system = importlib.import_module("viscoarm.control.system")
    traj = reach(P, Q_START, (0.06, 0.06), 1.0, t_hold_before=0.2, t_hold_after=0.3)
    ref = np.array([run_closed_loop(SimulatedArm(P, seed=s),
                                    system.make_controller(P, traj, feedforward="mechanical"),
                                    traj, seed=s).rmse() for s in range(3)])
    run = on_device_or_skip(device_sim,
                            system.make_controller(P, traj, feedforward="mechanical"), traj,
                            log_path=tmp_path / "dev.jsonl", params=P, seed=1, limits=relaxed(),
                            timeout=0.1, miss_policy="hold")
    raise_if_faulted(run)
    offset = np.array(run.meta["timing"]["device_t_read"]) - traj.t     # sampling instant - k dt
    if np.percentile(offset, 99) > 1e-3:
        pytest.skip(f"host too loaded for a timing comparison (samples taken up to "
                    f"{np.percentile(offset, 99) * 1e3:.1f} ms late, p99)")
    rel = np.abs(run.rmse() - ref.mean(axis=0)) / ref.mean(axis=0)
    assert np.all(rel < 0.02), (run.rmse(), ref.mean(axis=0))


RUNNER = """
import sys
import numpy as np
from viscoarm.control.feedback import torque_to_volts
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.loop.realtime import run_realtime
from viscoarm.trajectories import Q_START, reach
from viscoarm.params import load_params
P = load_params("paper")
traj = reach(P, Q_START, (0.05, 0.05), 20.0)
class P_:
    def reset(self, q0): pass
    def step(self, k, q):
        u = torque_to_volts(np.array([0.5, 0.1]) * (traj.q[k] - q), P)
        return u, {"feedback": u}
SimulatedArm(P).wait_until(1e-3)
print("start", flush=True)
run_realtime(SimulatedArm(P, seed=2), P_(), traj, params=P, log=sys.argv[1], miss_policy="hold")
"""


def test_kill_9_mid_run_leaves_a_loadable_log_of_every_tick_but_the_last(tmp_path):
    path = tmp_path / "killed.jsonl"
    proc = subprocess.Popen([sys.executable, "-c", RUNNER, str(path)], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "start"
        deadline = time.perf_counter() + 20
        while time.perf_counter() < deadline:           # until ~60 ticks are on disk
            if path.exists() and path.read_bytes().count(b"\n") > 60:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    data = read_ticklog(path)
    assert not data.complete and data.meta["kind"] == "realtime" and data.meta["n_steps"] == 2001
    ks = [t["k"] for t in data.ticks]
    assert len(ks) >= 60 and ks == list(range(len(ks)))
    cpr = np.asarray(P.equipment.encoder_counts, float)
    for t in data.ticks:                                # every tick whole and self-consistent
        assert np.allclose(t["q"], 2 * np.pi * np.asarray(t["counts"]) / cpr, rtol=0, atol=1e-15)
        assert t["device_t"] == pytest.approx(0.01 * t["k"]) and len(t["volts"]) == 2


def test_no_device_at_the_url_is_a_one_line_error(tmp_path):
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(ParameterError, match="expected a device answering HELLO"):
        run_on_device(f"udp://127.0.0.1:{port}", PD(TRAJ), TRAJ, log_path=tmp_path / "x.jsonl", params=P)
    with pytest.raises(ParameterError, match="device URL"):
        run_on_device("udp://127.0.0.1", PD(TRAJ), TRAJ, log_path=tmp_path / "x.jsonl", params=P)


def test_fault_before_the_first_tick_raises(tmp_path):
    class Unhomed(Recorder):
        def reset(self, **kw):
            r = self.inner.reset(**kw)
            r.status |= 1 << 4                      # STATUS_NOT_HOMED
            return r
    with pytest.raises(SafetyFault, match="not homed"):
        vc_run(Unhomed(SimulatedArm(P)), log=tmp_path / "rt.jsonl")
    log = read_ticklog(tmp_path / "rt.jsonl")
    assert log.ticks == [] and log.faults[0]["phase"] == "reset"
