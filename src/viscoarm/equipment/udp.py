"""The UDP transport of the hardware bridge: device addresses and the client,
:class:`UdpEquipment`, which drives a device through the packets of :mod:`.packets`.

Semantics of the clock (see ``docs/PROTOCOL.md`` "Clocks"): a device either runs its own clock
(hardware; ``viscoarm device-sim --clock wall``) or advances only on ``ADVANCE`` requests
(``--clock lockstep``, simulated time). :meth:`UdpEquipment.wait_until` sends ``ADVANCE`` to a
lockstep device and paces by the host's wall clock (sleep then spin) for a free-running one, so
both the simulated-time runner and the real-time loop drive either kind unchanged.
"""
from __future__ import annotations

import ipaddress
import math
import os
import select
import socket
import struct
import time
import zlib
from urllib.parse import urlsplit

import numpy as np

from ..errors import ParameterError
from .packets import (CAP_AUTH, CAP_HOLD, CAP_LOCKSTEP, ERR_AUTH, OLD_VERSIONS, ERROR_NAMES, FLAG_Q0, FLAG_SEED,
                      PACKET_SIZE, REP_ACK, REP_ERROR, REP_HELLO, REP_STATE, REQ_ADVANCE, REQ_HELLO,
                      REQ_READ, REQ_RELEASE, REQ_RESET, REQ_WRITE, SESSION_TYPES, U32_MAX,
                      AuthError, PacketError, Reply, Request, VersionError, decode_reply,
                      encode_request, load_key, VERSION)
from .protocol import STATUS_NOT_HOMED, Reading



class LinkError(RuntimeError):
    """The device did not answer, or answered with an error (a transport fault, not bad input).

    The safety supervisor turns it into a latched :class:`~viscoarm.errors.SafetyFault`.
    """


class LinkTimeout(LinkError):
    """No valid reply within the timeout (after the allowed retransmissions)."""


class DeviceError(LinkError):
    """The device answered a request with an ERROR reply."""

    def __init__(self, message: str, code: int):
        super().__init__(message)
        self.code = code


# ------------------------------------------------------------------------------------------------
# addresses

def parse_device_url(url: str) -> tuple[str, int]:
    """``"udp://HOST:PORT"`` -> ``(host, port)``.

    Any host is accepted (a real arm sits on a LAN); with the environment variable
    ``VISCOARM_LOOPBACK_ONLY=1`` (set by the test suite) only loopback addresses are.

    Raises
    ------
    ParameterError
        If the URL is not ``udp://HOST:PORT`` with 1 <= PORT <= 65535.
    """
    what = "device URL"
    if not isinstance(url, str):
        raise ParameterError(f"{what}: expected a string udp://HOST:PORT, got {url!r}")
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError:
        raise ParameterError(f"{what}: expected udp://HOST:PORT with PORT in 1..65535, got {url!r}")
    if parts.scheme != "udp" or not parts.hostname or port is None or not 1 <= port <= 65535 \
            or parts.path not in ("", "/") or parts.query or parts.fragment:
        raise ParameterError(f"{what}: expected udp://HOST:PORT with PORT in 1..65535, got {url!r}")
    host = parts.hostname
    if os.environ.get("VISCOARM_LOOPBACK_ONLY") == "1" and not is_loopback(host):
        raise ParameterError(f"{what}: expected a loopback host (VISCOARM_LOOPBACK_ONLY=1), "
                             f"got {host!r}")
    return host, port


def is_loopback(host: str) -> bool:
    """True for ``localhost``, 127.0.0.0/8 and ::1."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


# ------------------------------------------------------------------------------------------------
# client

def pace_until(deadline: float, *, spin: float = 1e-3, clock=time.perf_counter,
               sleep=time.sleep) -> float:
    """Sleep, then busy-wait, until ``clock() >= deadline``; returns ``clock()`` at exit.

    Parameters
    ----------
    deadline : float
        Target time on ``clock`` [s].
    spin : float
        Last stretch spent busy-waiting [s] (covers the OS sleep overshoot, 50-500 us).
    clock, sleep : callable
        Monotonic clock [s] and sleep function (replaceable for tests).
    """
    now = clock()
    if deadline - now > spin:
        sleep(deadline - now - spin)
    now = clock()
    while now < deadline:
        now = clock()
    return now


class UdpEquipment:
    """Equipment protocol over the UDP bridge (client side).

    Parameters
    ----------
    url : str
        ``"udp://HOST:PORT"`` of the device (any host; see :func:`parse_device_url`).
    timeout : float
        Time to wait for each reply to READ and WRITE [s]. Default 4 ms: well inside a 10 ms tick,
        far above a loopback or direct-Ethernet round trip (~0.1 ms).
    retries : int
        Retransmissions after a timeout (each with a new sequence number; every request is
        idempotent). Default 1: one lost packet costs one timeout and is logged as a link event.
    slow_timeout : float
        Timeout of HELLO, RESET and ADVANCE [s] (a lockstep simulation integrates on ADVANCE).
    counts_per_rev : tuple of int, optional
        Expected counts per revolution; checked against the device's HELLO reply.
    spin : float
        Busy-wait stretch of the wall-clock pacing in :meth:`wait_until` [s].
    key : bytes or str or Path, optional
        Shared key, or the path of its key file (:func:`~viscoarm.equipment.packets.load_key`),
        of a device that authenticates: every packet then carries a MAC and every reply must.

    Attributes
    ----------
    counts_per_rev : tuple of int
        From the device's HELLO reply [counts/rev].
    lockstep : bool
        The device advances only on ADVANCE (simulated time).
    hold : bool
        RESET leaves the arm where it is (``CAP_HOLD``: hardware, ``device-sim --reset hold``);
        the host must bring the arm to a run's start posture itself.
    homed : bool
        The device's counters were homed when this client connected (HELLO status without
        ``NOT_HOMED``): on a hold device the q0 of a RESET is then not used.
    watchdog : float
        Device watchdog timeout [s] reported by HELLO (0: none).
    link_events : list of tuple
        ``(kind, seq, detail)`` transport anomalies since the last :meth:`pop_link_events`:
        ``"malformed"``, ``"duplicate"`` (a reply already consumed), ``"out_of_order"`` (a reply to
        an abandoned request), ``"unexpected"`` (a seq never sent), ``"retransmit"``.
    """

    def __init__(self, url: str, *, timeout: float = 0.004, retries: int = 1,
                 slow_timeout: float = 2.0, counts_per_rev=None, spin: float = 1e-3,
                 key=None):
        host, port = parse_device_url(url)
        self.key = key if key is None or isinstance(key, bytes) else load_key(key)
        for name, v in (("timeout", timeout), ("slow_timeout", slow_timeout)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"UdpEquipment {name}: expected a positive number [s], "
                                     f"got {v!r}")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ParameterError(f"UdpEquipment retries: expected an integer >= 0, got {retries!r}")
        self.url, self.timeout, self.retries = url, timeout, retries
        self.slow_timeout, self.spin = slow_timeout, spin
        self.link_events: list[tuple] = []
        self._seq = 0
        self._consumed_upto = 0        # every seq <= this was answered or abandoned
        self._answered: set[int] = set()   # recent answered seqs (for duplicate detection)
        self._origin = None            # host perf_counter at the device's t = 0 (free-running)
        self.session = 0               # id of the session the last RESET started
        self._want_session = 0         # session a reply must name (0: any)
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise ParameterError(f"device URL: expected a resolvable host, got {host!r} ({exc})")
        family, _, _, _, addr = infos[0]
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self._sock.connect(addr)
            self._sock.setblocking(False)
            rep = self._transact(REQ_HELLO, timeout=slow_timeout, retries=max(retries, 2))
        except DeviceError as exc:
            self._sock.close()
            if exc.code == ERR_AUTH:
                need = "the device's key file (--key)" if self.key is None else "the same key"
                raise ParameterError(f"device {url}: expected {need}, got a refusal: "
                                     f"{ERROR_NAMES[ERR_AUTH]}") from None
            raise
        except LinkTimeout as exc:
            old = [e for e in self.link_events if e[0] == "old_version"] or self._probe_old()
            self._sock.close()
            if old:
                raise ParameterError(f"device {url}: expected a device speaking protocol "
                                     f"version {VERSION}, got {old[0][2]}") from None
            raise exc
        except BaseException:
            self._sock.close()
            raise
        if rep.type != REP_HELLO or min(rep.counts) < 1 or not math.isfinite(rep.t) or rep.t < 0:
            self._sock.close()
            raise LinkError(f"device {url}: HELLO reply: expected type 0x81 with counts per "
                            f"revolution >= 1, got type {rep.type:#04x} counts {rep.counts}")
        self.link_events.clear()       # retransmitted HELLOs while the device starts are harmless
        self.counts_per_rev = (int(rep.counts[0]), int(rep.counts[1]))
        self.lockstep = bool(rep.arg & CAP_LOCKSTEP)
        self.authenticated = bool(rep.arg & CAP_AUTH)
        self.hold = bool(rep.arg & CAP_HOLD)
        self.homed = not rep.status & STATUS_NOT_HOMED
        self.watchdog = float(rep.t)
        if counts_per_rev is not None \
                and tuple(int(c) for c in counts_per_rev) != self.counts_per_rev:
            self._sock.close()
            raise ParameterError(f"device {url} counts per revolution: expected "
                                 f"{tuple(counts_per_rev)}, got {self.counts_per_rev}")
        self.t = 0.0
        self.status = 0

    # ---- transport ----
    def _probe_old(self, timeout: float = 0.2) -> list:
        """After an unanswered HELLO: ask in each older protocol version (which a device of that
        version answers, and a current one refuses in that version); ``[("old_version", None,
        detail)]`` if an old device answered, else []."""
        for version in sorted(OLD_VERSIONS, reverse=True):
            found = self._probe_version(version, timeout)
            if found:
                return found
        return []

    def _probe_version(self, version: int, timeout: float) -> list:
        body = struct.pack("<4sBBHIIdd", b"VARM", version, REQ_HELLO, 0, U32_MAX, 0, 0.0, 0.0)
        try:
            self._sock.send(body + struct.pack("<I", zlib.crc32(body)))
        except OSError:
            return []
        end = time.perf_counter() + timeout
        while (left := end - time.perf_counter()) > 0:
            r, _, _ = select.select([self._sock], [], [], left)
            if not r:
                break
            try:
                data = self._sock.recv(512)
            except OSError:
                return []
            try:
                decode_reply(data, self.key)
            except VersionError as exc:
                if exc.version == version and data[5] != REP_ERROR:
                    return [("old_version", None, f"a version {version} device (update its "
                                                  f"firmware to version {VERSION}: "
                                                  f"docs/PROTOCOL.md)")]
            except PacketError:
                pass
        return []

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & U32_MAX
        if self._seq == 0:          # 0 is never used; a wrap resets the bookkeeping
            self._seq, self._consumed_upto = 1, 0
            self._answered.clear()
        return self._seq

    def _classify(self, data: bytes, want: int | None) -> Reply | None:
        """Decode one received datagram; returns it if it answers ``want``, else logs it."""
        try:
            rep = decode_reply(data, self.key)
        except VersionError as exc:
            self.link_events.append(("old_version", None, str(exc)))
            return None
        except AuthError as exc:
            # an unauthenticated ERROR 10 can only make the host stop: accept it as a reason
            if self.key is not None and len(data) == PACKET_SIZE:
                try:
                    rep = decode_reply(data)
                except PacketError:
                    rep = None
                if rep is not None and rep.type == REP_ERROR and rep.arg == ERR_AUTH \
                        and want is not None and rep.seq == want:
                    return rep
            self.link_events.append(("malformed", None, str(exc)))
            return None
        except PacketError as exc:
            self.link_events.append(("malformed", None, str(exc)))
            return None
        if want is not None and rep.seq == want:
            if self._want_session and rep.type in (REP_STATE, REP_ACK) \
                    and rep.arg != self._want_session:
                self.link_events.append(("unexpected", rep.seq, f"reply of another session "
                                         f"({rep.arg:#010x}, expected {self._want_session:#010x})"))
                return None
            return rep
        if rep.seq in self._answered:
            self.link_events.append(("duplicate", rep.seq, "reply to an answered request"))
        elif 0 < rep.seq <= self._consumed_upto or (want is not None and rep.seq < want):
            self.link_events.append(("out_of_order", rep.seq, "reply to an abandoned request"))
        else:
            self.link_events.append(("unexpected", rep.seq, "reply to a request never sent"))
        return None

    def _recv_one(self, want: int, deadline: float) -> Reply | None:
        while True:
            left = deadline - time.perf_counter()
            if left <= 0:
                return None
            r, _, _ = select.select([self._sock], [], [], left)
            if not r:
                return None
            try:
                data = self._sock.recv(512)
            except (BlockingIOError, InterruptedError):
                continue
            except ConnectionRefusedError:
                raise LinkError(f"device {self.url}: connection refused (no device on that port)")
            except OSError as exc:
                raise LinkError(f"device {self.url}: receive failed ({exc})")
            rep = self._classify(data, want)
            if rep is not None:
                return rep

    def _drain(self) -> None:
        """Classify whatever is already waiting in the socket (late or duplicated replies)."""
        while True:
            try:
                data = self._sock.recv(512)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            self._classify(data, None)

    def _transact(self, typ: int, *, flags=0, arg=0, x0=0.0, x1=0.0, timeout=None,
                  retries=None) -> Reply:
        timeout = self.timeout if timeout is None else timeout
        retries = self.retries if retries is None else retries
        self._drain()
        if typ in SESSION_TYPES:             # session requests carry its id
            arg = self._want_session = self.session
        else:
            self._want_session = 0
        for attempt in range(retries + 1):
            seq = self._next_seq()
            pkt = encode_request(Request(typ, seq, flags, arg, x0, x1), self.key)
            t_send = time.perf_counter()
            try:
                self._sock.send(pkt)
            except ConnectionRefusedError:
                raise LinkError(f"device {self.url}: connection refused (no device on that port)")
            except OSError as exc:
                raise LinkError(f"device {self.url}: send failed ({exc})")
            rep = self._recv_one(seq, t_send + timeout)
            self._consumed_upto = seq
            if rep is not None:
                self.rtt = time.perf_counter() - t_send
                self._answered.add(seq)
                if len(self._answered) > 64:
                    self._answered.discard(min(self._answered))
                self._drain()
                if rep.type == REP_ERROR:
                    raise DeviceError(f"device {self.url}: request {typ:#04x} refused: "
                                      f"{ERROR_NAMES.get(rep.arg, f'error {rep.arg}')}", rep.arg)
                return rep
            if attempt < retries:
                self.link_events.append(("retransmit", seq,
                                         f"no reply within {timeout * 1e3:.1f} ms"))
        raise LinkTimeout(f"device {self.url}: no reply to request {typ:#04x} seq {seq} within "
                          f"{timeout * 1e3:.1f} ms ({retries + 1} attempts)")

    def pop_link_events(self) -> list[tuple]:
        """Return and clear the transport anomalies seen since the last call."""
        ev, self.link_events = self.link_events, []
        return ev

    # ---- Equipment protocol ----
    def reset(self, *, q0=None, seed: int | None = None) -> Reading:
        """Home the device at ``q0`` [rad] (device default if None), reseed a simulated one.

        Raises
        ------
        ParameterError
            If q0 is not two finite numbers or seed is not in [0, 2^32).
        """
        flags, x0, x1, arg = 0, 0.0, 0.0, 0
        if q0 is not None:
            q = np.asarray(q0, dtype=float).reshape(-1)
            if q.shape != (2,) or not np.all(np.isfinite(q)):
                raise ParameterError(f"reset q0: expected 2 finite angles [rad], got {q0!r}")
            flags, x0, x1 = flags | FLAG_Q0, float(q[0]), float(q[1])
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) \
                    or not 0 <= seed <= U32_MAX:
                raise ParameterError(f"reset seed: expected an integer in [0, 2^32), got {seed!r}")
            flags, arg = flags | FLAG_SEED, int(seed)
        rep = self._transact(REQ_RESET, flags=flags, arg=arg, x0=x0, x1=x1,
                             timeout=self.slow_timeout)
        self.session = rep.arg
        self._origin = time.perf_counter() - rep.t
        return self._reading(rep)

    def _reading(self, rep: Reply) -> Reading:
        self.t, self.status = rep.t, rep.status
        return Reading(t=rep.t, counts=np.array(rep.counts, dtype=np.int64), status=rep.status,
                       info={"seq": rep.seq, "rtt": self.rtt})

    def read(self) -> Reading:
        """Sample the encoders (one READ round trip)."""
        rep = self._transact(REQ_READ)
        if rep.type != REP_STATE:
            raise LinkError(f"device {self.url}: READ reply: expected type 0x82, "
                            f"got {rep.type:#04x}")
        return self._reading(rep)

    def write(self, volts) -> None:
        """Send the DA command voltages [V], shape (2,) (one WRITE round trip).

        Non-finite values are sent as they are: the device refuses them (the safety supervisor
        stops them before they get here).
        """
        v = np.asarray(volts, dtype=float).reshape(-1)
        if v.shape != (2,):
            raise ParameterError(f"write volts: expected 2 voltages [V], got shape {v.shape}")
        rep = self._transact(REQ_WRITE, x0=float(v[0]), x1=float(v[1]))
        self.t, self.status = rep.t, rep.status

    def wait_until(self, t: float) -> None:
        """Let device time run to ``t`` [s].

        A lockstep device is sent ADVANCE(t) and integrates; for a free-running device (hardware)
        the host sleeps then spins until its wall clock reaches the device's t = 0 (estimated at
        reset as the arrival of the RESET reply) plus ``t``.
        """
        if self.lockstep:
            rep = self._transact(REQ_ADVANCE, x0=float(t), timeout=self.slow_timeout)
            self.t, self.status = rep.t, rep.status
        else:
            if self._origin is None:
                raise LinkError(f"device {self.url}: wait_until before reset")
            pace_until(self._origin + float(t), spin=self.spin)

    def release(self) -> None:
        """End the session: the device zeroes its outputs and is free for another host."""
        if self._origin is not None:
            self._transact(REQ_RELEASE, retries=2)
            self._origin, self.session = None, 0

    def close(self) -> None:
        """Command zero voltage, release the device (best effort each) and close the socket;
        safe to call twice."""
        if self._sock.fileno() < 0:
            return
        try:
            if self._origin is not None:
                self._transact(REQ_WRITE, x0=0.0, x1=0.0, retries=2)
        except (LinkError, OSError):
            pass
        try:
            self.release()
        except (LinkError, OSError):
            pass
        finally:
            self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    rtt = float("nan")

    def __repr__(self) -> str:
        return f"UdpEquipment({self.url!r}, lockstep={getattr(self, 'lockstep', None)})"

