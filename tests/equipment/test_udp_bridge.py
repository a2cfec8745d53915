"""UDP bridge end to end on loopback: client (UdpEquipment) <-> DeviceServer(SimulatedArm)."""
import math
import socket
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from viscoarm.equipment.device_server import DeviceServer
from viscoarm.equipment.simulated import SimulatedArm
from viscoarm.equipment.packets import (ERR_BAD_VALUE, ERR_NOT_OWNER, ERR_NOT_RESET,
                                        ERR_UNSUPPORTED, REP_ERROR, REP_HELLO, REQ_ADVANCE,
                                        REQ_HELLO, REQ_READ, REQ_RESET, REQ_WRITE, Reply, Request,
                                        decode_reply, encode_reply, encode_request)
from viscoarm.equipment.protocol import STATUS_WATCHDOG
from viscoarm.equipment.udp import DeviceError, LinkError, LinkTimeout, UdpEquipment
from viscoarm.errors import ParameterError
from viscoarm.loop.reference import run_closed_loop
from viscoarm.trajectories import Q_START, reach
from viscoarm.params import load_params
from simple_pd import PD

P = load_params("paper")


@pytest.fixture(autouse=True)
def _loopback_only(monkeypatch):
    monkeypatch.setenv("VISCOARM_LOOPBACK_ONLY", "1")


@pytest.fixture
def lockstep():
    srv = DeviceServer(SimulatedArm(P, seed=3), clock="lockstep").start()
    try:
        yield srv
    finally:
        srv.stop()
        srv.close()


def short_traj():
    return reach(P, Q_START, (0.03, 0.03), 0.5, t_hold_before=0.1, t_hold_after=0.2)


def test_bridge_run_is_bit_identical_to_in_process(lockstep):
    traj = short_traj()
    ref = run_closed_loop(SimulatedArm(P, seed=3), PD(traj), traj, seed=11)
    with UdpEquipment(lockstep.url, timeout=0.5) as dev:
        got = run_closed_loop(dev, PD(traj), traj, seed=11)
    assert np.array_equal(got.q, ref.q) and np.array_equal(got.volts, ref.volts)
    assert np.array_equal(got.status, ref.status)
    assert np.max(np.abs(ref.volts)) > 0.3          # the run did drive the arm


def test_hello_handshake(lockstep):
    with UdpEquipment(lockstep.url, timeout=0.5) as dev:
        assert dev.counts_per_rev == (16384, 4096)
        assert dev.lockstep and dev.watchdog == pytest.approx(0.05)
    with pytest.raises(ParameterError, match="counts per revolution"):
        UdpEquipment(lockstep.url, timeout=0.5, counts_per_rev=(4096, 4096))


def test_device_refuses_what_it_cannot_do(lockstep):
    with UdpEquipment(lockstep.url, timeout=0.5) as dev:
        with pytest.raises(DeviceError, match="not reset") as err:
            dev.read()
        assert err.value.code == ERR_NOT_RESET
        dev.reset(q0=(0.5, 1.5), seed=1)
        dev.write([1.0, 1.0])
        with pytest.raises(DeviceError) as err:
            dev.write([math.nan, 0.0])
        assert err.value.code == ERR_BAD_VALUE
        assert lockstep.commands[-1][1:] == (0.0, 0.0)     # refused command -> safe output
        with UdpEquipment(lockstep.url, timeout=0.5) as other:           # a second host may not drive it
            with pytest.raises(DeviceError) as err:
                other.write([1.0, 1.0])
            assert err.value.code == ERR_NOT_OWNER
        with pytest.raises(DeviceError):
            dev.wait_until(1e6)                              # beyond max_advance
        for bad in ((math.inf, 0.0), (1.0,)):
            with pytest.raises(ParameterError, match="q0"):
                dev.reset(q0=bad)
        with pytest.raises(ParameterError, match="seed"):
            dev.reset(seed=-1)


def test_wall_clock_device_refuses_advance_and_paces_by_wall_clock():
    with DeviceServer(SimulatedArm(P, seed=3), clock="wall").start() as srv, \
            UdpEquipment(srv.url, timeout=0.05) as dev:
        assert not dev.lockstep
        dev.reset(q0=(0.5, 1.5))
        with pytest.raises(DeviceError) as err:
            dev._transact(REQ_ADVANCE, x0=1.0, timeout=0.5)
        assert err.value.code == ERR_UNSUPPORTED
        dev.reset(q0=(0.5, 1.5))
        t0 = time.perf_counter()
        dev.wait_until(0.08)
        r = dev.read()
        assert 0.079 < time.perf_counter() - t0 < 1.0       # paced by the wall clock (an upper
        assert 0.079 < r.t < 1.0                             # bound a loaded host keeps too)


def test_device_watchdog_zeroes_outputs_and_latches(lockstep):
    with UdpEquipment(lockstep.url, timeout=0.5) as dev:
        dev.reset(q0=(0.5, 1.5), seed=1)
        dev.wait_until(0.2)                  # disarmed until the first WRITE: nothing happens
        assert dev.read().status & STATUS_WATCHDOG == 0
        dev.write([2.0, 1.0])                # armed at t = 0.2
        dev.wait_until(0.24)
        assert dev.read().status & STATUS_WATCHDOG == 0
        dev.wait_until(0.5)                  # host "died": no WRITE for 300 ms
        assert lockstep.commands[-1] == (pytest.approx(0.25), 0.0, 0.0)   # zeroed at 0.2 + 0.05
        assert dev.read().status & STATUS_WATCHDOG
        n = len(lockstep.commands)
        dev.write([2.0, 1.0])                # ignored until RESET
        assert len(lockstep.commands) == n
        dev.reset(q0=(0.5, 1.5))
        assert dev.read().status & STATUS_WATCHDOG == 0


def test_close_commands_zero(lockstep):
    dev = UdpEquipment(lockstep.url, timeout=0.5)
    dev.reset(q0=(0.5, 1.5))
    dev.write([1.0, -1.0])
    dev.close()
    dev.close()                              # idempotent
    assert lockstep.commands[-1][1:] == (0.0, 0.0)


def test_no_device_is_a_link_error():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                                # nothing listens there now
    t0 = time.perf_counter()
    with pytest.raises(LinkError):
        UdpEquipment(f"udp://127.0.0.1:{port}", slow_timeout=0.05)
    assert time.perf_counter() - t0 < 1.0


# ---- the server never dies ----------------------------------------------------------------

@pytest.fixture(scope="module")
def shared_server():
    srv = DeviceServer(SimulatedArm(P, seed=3), clock="lockstep").start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect(("127.0.0.1", srv.port))
    sock.settimeout(1.0)
    try:
        yield srv, sock
    finally:
        sock.close()
        srv.stop()
        srv.close()


def _hello_ok(sock) -> bool:
    sock.send(encode_request(Request(REQ_HELLO, 99)))
    while True:
        rep = decode_reply(sock.recv(512))
        if rep.seq == 99:
            return rep.type == REP_HELLO


def _drain(sock):
    sock.settimeout(0.0)
    try:
        while True:
            sock.recv(512)
    except (BlockingIOError, OSError):
        pass
    finally:
        sock.settimeout(1.0)


SHARED = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@given(st.lists(st.binary(max_size=80), max_size=10))
@settings(max_examples=60, **SHARED)
def test_server_survives_random_datagrams(shared_server, datagrams):
    srv, sock = shared_server
    for d in datagrams:
        sock.send(d)
    _drain(sock)
    assert _hello_ok(sock) and srv._thread.is_alive()


@given(st.lists(st.tuples(st.sampled_from([REQ_HELLO, REQ_RESET, REQ_READ, REQ_WRITE, REQ_ADVANCE]),
                          st.integers(0, 2**32 - 1), st.integers(0, 2**16 - 1),
                          st.integers(0, 2**32 - 1), st.floats(), st.floats()), max_size=8))
@settings(max_examples=60, **SHARED)
def test_server_survives_valid_packets_with_any_values(shared_server, reqs):
    """Well-formed packets with arbitrary field values (NaN, inf, huge times, random flags):
    each gets a reply or an ERROR, the server stays up and its device stays consistent."""
    srv, sock = shared_server
    for typ, seq, flags, arg, x0, x1 in reqs:
        if typ == REQ_ADVANCE and x0 == x0 and abs(x0) < 1e300:
            x0 = min(x0, srv._t + 0.05)      # keep the simulated time the test costs bounded
        sock.send(encode_request(Request(typ, seq, flags, arg, x0, x1)))
        rep = decode_reply(sock.recv(512))
        assert rep.seq == seq
        if typ == REQ_WRITE and not (math.isfinite(x0) and math.isfinite(x1)):
            assert rep.type == REP_ERROR
    assert _hello_ok(sock) and srv._thread.is_alive()
    assert np.all(np.isfinite(srv.equipment.state))


# ---- the client never dies ----------------------------------------------------------------

class GarbageDevice:
    """A fake device answering every request with the given datagrams, then (optionally) a
    valid reply."""

    def __init__(self, garbage, then_valid=True):
        self.garbage, self.then_valid = garbage, then_valid
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    @property
    def url(self):
        return f"udp://127.0.0.1:{self.sock.getsockname()[1]}"

    def run(self):
        while not self.stop.is_set():
            try:
                data, addr = self.sock.recvfrom(512)
            except (socket.timeout, OSError):
                continue
            from viscoarm.equipment.packets import PacketError, decode_request
            try:
                req = decode_request(data)
            except PacketError:           # e.g. the client's version 1 probe
                continue
            for g in self.garbage:
                self.sock.sendto(g, addr)
            if self.then_valid:
                self.sock.sendto(encode_reply(Reply(REP_HELLO if req.type == REQ_HELLO else 0x82,
                                                    req.seq, 0, 0, 0.0, (16384, 4096))), addr)

    def close(self):
        self.stop.set()
        self.thread.join(1.0)
        self.sock.close()


@given(st.lists(st.binary(max_size=60), min_size=1, max_size=5))
@settings(max_examples=25, deadline=None)
def test_client_survives_garbage_replies(garbage):
    dev_ = GarbageDevice(garbage)
    try:
        dev = UdpEquipment(dev_.url, timeout=0.2, slow_timeout=0.5)
        try:
            r = dev.reset()
            assert list(r.counts) == [16384, 4096]
            ev = dev.pop_link_events()
            assert {e[0] for e in ev} <= {"malformed", "duplicate", "out_of_order", "unexpected"}
        finally:
            dev._sock.close()
    finally:
        dev_.close()


def test_client_times_out_cleanly_on_a_device_that_only_sends_garbage():
    dev_ = GarbageDevice([b"junk", b"VARM" + bytes(32)], then_valid=False)
    try:
        with pytest.raises(LinkTimeout, match="no reply"):
            UdpEquipment(dev_.url, timeout=0.01, slow_timeout=0.05)
    finally:
        dev_.close()
