"""Serve any Equipment over the UDP bridge protocol (the device side of ``docs/PROTOCOL.md``).

``viscoarm device-sim`` runs a :class:`DeviceServer` around a ``SimulatedArm`` so that the host
talks to it exactly as it would talk to hardware. The server is one thread with one socket and a
``select`` loop; nothing a client sends can stop it: malformed packets are counted and dropped,
requests the device cannot carry out get an ERROR reply.

Clocks
------
``clock="wall"`` (like hardware): device time is the wall time since the last RESET. Before every
request, and every ``idle_step`` seconds when no request comes, the simulation is advanced to
"now" with the last command held (zero-order hold). ADVANCE requests are refused. The simulation
must run faster than real time (the paper preset: about 4 % of a core).

``clock="lockstep"`` (simulated time): device time moves only on ADVANCE(t); a run through the
bridge is then bit-identical to the same run in process, and as fast as the simulation.

Reset
-----
``reset="teleport"`` (the simulation's convenience): every RESET places the arm at rest at q0 and
homes the counters there. ``reset="hold"`` (like hardware; HELLO reports ``CAP_HOLD``): RESET
zeroes the outputs, clears the faults and starts a session but leaves the arm where it is, moving
or not; the first RESET after start homes the counters to the q0 given (the simulated arm starts
there, like an arm placed by hand and homed at power-up), every later one keeps them (its q0 is
checked but not used), across sessions and RELEASE. The served equipment must then have a
``rearm(seed=None)`` method (zero outputs, time 0, the state kept): ``SimulatedArm`` has one.

Watchdog
--------
If no WRITE arrives for ``watchdog`` seconds of device time after the first one, the device
zeroes its outputs at exactly ``t_last_write + watchdog``, raises ``STATUS_WATCHDOG`` and ignores
further WRITEs until the next RESET: a host that died cannot leave the motors driven.

Ownership and sessions
----------------------
A RESET the device accepts makes its sender (address and port: one socket) the owner and starts
a session with a fresh random id. While the owner holds the device, a RESET or any other request
from another address gets ERROR 4 and changes nothing. The owner lets go with RELEASE (outputs
zero, the device back to its power-up state); otherwise ownership passes only when its watchdog
has zeroed the outputs or the owner has sent nothing for ``watchdog`` seconds (wall clock; with
the watchdog disabled, only RELEASE frees the device). Within a session every request must carry
the session id and a sequence number above the previous one: a replayed or stale packet gets
ERROR 8 (or 9) and changes nothing. With a shared ``key`` every packet must carry its MAC (an
unauthenticated request gets an unauthenticated ERROR 10, nothing else). A RESET to a posture
outside the joint limits gets ERROR 3; the ACK of a WRITE clipped by the DA carries
``DA_SATURATED``.
"""
from __future__ import annotations

import gc
import heapq
import math
import secrets
import select
import socket
import sys
import threading
import time
from collections import deque

import numpy as np

from ..errors import ParameterError, ViscoarmError
from .faults import FaultyEquipment, TransportFaults, split_faults
from .packets import (CAP_AUTH, CAP_HOLD, CAP_LOCKSTEP, ERR_AUTH, OLD_VERSIONS, ERR_BAD_VALUE, ERR_DEVICE,
                      ERR_NOT_OWNER, ERR_NOT_RESET, ERR_REPLAY, ERR_SESSION, ERR_UNSUPPORTED,
                      ERR_VERSION, FLAG_Q0, FLAG_SEED, I32_MAX, I32_MIN, KNOWN_FLAGS, REP_ACK,
                      REP_ERROR, REP_HELLO, REP_STATE, REQ_ADVANCE, REQ_HELLO, REQ_READ,
                      REQ_RELEASE, REQ_RESET, REQ_WRITE, AuthError, PacketError,
                      Reply, VersionError, decode_request, encode_reply, peek_seq)
from .protocol import STATUS_DA_SATURATED, STATUS_NOT_HOMED, STATUS_WATCHDOG
from .udp import is_loopback

CLOCKS = ("wall", "lockstep")
RESET_MODES = ("teleport", "hold")


class DeviceServer:
    """UDP server around one Equipment.

    Parameters
    ----------
    equipment : Equipment
        The device served (closed by :meth:`close`).
    host : str
        Address to bind; loopback only unless ``allow_remote``.
    port : int
        UDP port (0: any free port, see :attr:`port`).
    clock : {"wall", "lockstep"}
        See module docstring.
    watchdog : float
        Device watchdog timeout [s] (0 disables it). Default 0.05 s: five 10 ms periods.
    faults : list of str or FaultSpec
        Injected faults (``viscoarm.equipment.faults``); device kinds wrap ``equipment``.
    seed : int
        Seed of the random transport faults.
    idle_step : float
        Longest time between two advances of a wall-clock simulation [s]. Default 1 ms: the
        simulation keeps up with the wall clock in small chunks, so a READ only integrates the
        last fraction of a millisecond before it answers (~50 us for the paper preset) instead
        of a whole period (~0.4 ms).
    max_advance : float
        Largest single ADVANCE step accepted [s] (guards against a bogus target time).
    allow_remote : bool
        Allow a non-loopback ``host``.
    key : bytes, optional
        Shared key (:func:`~viscoarm.equipment.packets.load_key`): every packet must carry its
        MAC, and every reply does.
    q_limits : tuple, optional
        ``((q1_min, q2_min), (q1_max, q2_max))`` [rad]: RESET refuses a posture outside them.
        Default: the joint limits of the equipment's parameters (``equipment.params.arm``), if it
        has them.
    da_range : float, optional
        DA range [V]: a WRITE beyond it is acknowledged with ``DA_SATURATED`` (default: the
        equipment parameters' ``da_range``, if any).
    reset : {"teleport", "hold"}
        What RESET does to the arm (module docstring, "Reset").

    Attributes
    ----------
    stats : dict
        Counters: ``requests``, ``malformed``, ``errors``, ``watchdog_trips``, ``refused_owner``
        (requests from a host that does not own the device), ``replays`` (old sequence numbers
        or sessions), ``unauthenticated``, ``old_version`` (the transport fault counts are in
        ``transport.counts``).
    commands : collections.deque
        ``(t [s], v1 [V], v2 [V])`` for every voltage change applied to the device, including the
        zeroing by the watchdog and at shutdown (last 100000).
    """

    def __init__(self, equipment, *, host: str = "127.0.0.1", port: int = 0, clock: str = "wall",
                 watchdog: float = 0.05, faults=(), seed: int = 0, idle_step: float = 0.001,
                 max_advance: float = 10.0, allow_remote: bool = False, key: bytes | None = None,
                 q_limits=None, da_range: float | None = None, reset: str = "teleport"):
        if reset not in RESET_MODES:
            raise ParameterError(f"device reset: expected one of {', '.join(RESET_MODES)}, "
                                 f"got {reset!r}")
        if reset == "hold" and not callable(getattr(equipment, "rearm", None)):
            raise ParameterError(f"device reset hold: expected equipment with a rearm() method "
                                 f"(SimulatedArm), got {type(equipment).__name__}")
        if clock not in CLOCKS:
            raise ParameterError(f"device clock: expected one of {', '.join(CLOCKS)}, "
                                 f"got {clock!r}")
        if not (isinstance(watchdog, (int, float)) and math.isfinite(watchdog) and watchdog >= 0):
            raise ParameterError(f"device watchdog: expected a number >= 0 [s], got {watchdog!r}")
        if not allow_remote and not is_loopback(host):
            raise ParameterError(f"device host: expected a loopback address (127.0.0.1, ::1), "
                                 f"got {host!r}")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ParameterError(f"device port: expected an integer in 0..65535, got {port!r}")
        if key is not None and (not isinstance(key, bytes) or len(key) < 16):
            raise ParameterError(f"device key: expected at least 16 bytes, got {key!r:.20}")
        params = _params_of(equipment)
        if q_limits is None and params is not None:
            q_limits = (tuple(params.arm.q_min), tuple(params.arm.q_max))
        if da_range is None and params is not None:
            da_range = float(params.equipment.da_range)
        self.key, self.q_limits, self.da_range = key, q_limits, da_range
        transport, device = split_faults(faults)
        # warm up: the first integration of a process loads the compiled kernels (~0.2 s of
        # numba cache loading), far beyond a client's 4 ms reply timeout; the client's RESET
        # puts the equipment back to its initial state
        equipment.reset()
        equipment.wait_until(1e-3)
        equipment.reset()
        self.equipment = FaultyEquipment(equipment, device) if device else equipment
        self.transport = TransportFaults(transport, seed=seed)
        self.clock, self.watchdog, self.idle_step, self.max_advance = clock, float(watchdog), \
            float(idle_step), float(max_advance)
        self.reset_mode = reset
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise ParameterError(f"device port: expected a free UDP port on {host}, "
                                 f"got {port} ({exc})")
        self._sock.setblocking(False)
        self.host, self.port = host, self._sock.getsockname()[1]
        self.stats = {"requests": 0, "malformed": 0, "errors": 0, "watchdog_trips": 0,
                      "refused_owner": 0, "replays": 0, "unauthenticated": 0, "old_version": 0}
        self.commands: deque = deque(maxlen=100000)
        self._stop = threading.Event()
        self._thread = None
        self._homed = False           # a session is open (RESET accepted, no RELEASE since)
        self._counters_homed = False  # the counters are homed (hold: since the first RESET)
        self._owner = None            # address of the owner (None: free)
        self._session = 0             # id of the owner's session
        self._last_seq = 0            # highest seq of the session
        self._owner_seen = 0.0        # wall time of the owner's last valid request
        self._t = 0.0                 # device time the simulation has reached [s]
        self._t0_wall = 0.0
        self._volts = np.zeros(2)
        self._last_write = None       # device time of the last WRITE (None: watchdog disarmed)
        self._tripped = False
        self._status = 0
        self._sendq: list = []        # heap of (send_time, n, packet, addr)
        self._n = 0
        self._close_lock = threading.Lock()

    @property
    def url(self) -> str:
        """``udp://host:port`` to give to :class:`~viscoarm.equipment.udp.UdpEquipment`."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"udp://{host}:{self.port}"

    # ---- simulation clock ----
    def _now(self) -> float:
        return time.perf_counter() - self._t0_wall

    def _apply(self, v) -> None:
        self.equipment.write(v)
        self._volts = np.array(v, dtype=float)
        self.commands.append((self._t, float(self._volts[0]), float(self._volts[1])))

    def _advance(self, t: float) -> None:
        """Run the device to time ``t`` [s], tripping the watchdog on the way if due."""
        if not self._homed or t <= self._t:
            return
        if self.watchdog > 0 and self._last_write is not None and not self._tripped:
            t_trip = self._last_write + self.watchdog
            if t_trip <= t:
                if t_trip > self._t:
                    self.equipment.wait_until(t_trip)
                    self._t = t_trip
                self._tripped = True
                self.stats["watchdog_trips"] += 1
                self._apply(np.zeros(2))
        self.equipment.wait_until(t)
        self._t = t

    # ---- request handling ----
    def _status_bits(self) -> int:
        s = self._status & 0xFFFF
        if self._tripped:
            s |= STATUS_WATCHDOG
        if not self._counters_homed:
            s |= STATUS_NOT_HOMED
        return s

    def _reply(self, typ, seq, *, t=None, counts=(0, 0)) -> Reply:
        """A STATE or ACK of the current session (its id in ``arg``)."""
        return Reply(typ, seq, self._status_bits(), self._session, self._t if t is None else t,
                     counts)

    def _error(self, seq, code) -> Reply:
        self.stats["errors"] += 1
        return Reply(REP_ERROR, seq, self._status_bits(), code, self._t, (0, 0))

    def _state(self, seq, reading) -> Reply:
        self._status = int(reading.status)
        c = np.asarray(reading.counts).reshape(-1)
        if c.shape != (2,) or not all(I32_MIN <= int(x) <= I32_MAX for x in c):
            return self._error(seq, ERR_DEVICE)
        return self._reply(REP_STATE, seq, t=float(reading.t), counts=(int(c[0]), int(c[1])))

    def handle(self, data: bytes, addr) -> Reply | None:
        """Answer one datagram (None: malformed, dropped). Never raises for client input.

        Version 1 requests and requests failing authentication are answered by
        :meth:`handle_packet`'s special replies; here they are dropped."""
        out = self.handle_packet(data, addr)
        return out if out is None or isinstance(out, Reply) else None

    def handle_packet(self, data: bytes, addr):
        """Answer one datagram: a :class:`Reply` (encoded with the key by :meth:`_send`), raw
        reply bytes (the refusal of a version 1 or unauthenticated request), or None (malformed,
        dropped)."""
        try:
            req = decode_request(data, self.key)
        except VersionError as exc:
            self.stats["old_version"] += 1
            seq = peek_seq(data)
            if seq is None or exc.version not in OLD_VERSIONS:
                return None
            return encode_reply(Reply(REP_ERROR, seq, 0, ERR_VERSION, self._t),
                                version=exc.version)
        except AuthError:
            self.stats["unauthenticated"] += 1
            seq = peek_seq(data)
            return None if seq is None else encode_reply(
                Reply(REP_ERROR, seq, self._status_bits(), ERR_AUTH, self._t))
        except PacketError:
            self.stats["malformed"] += 1
            return None
        self.stats["requests"] += 1
        if req.type == REQ_HELLO:
            cpr = tuple(int(c) for c in self.equipment.counts_per_rev)
            caps = (CAP_LOCKSTEP if self.clock == "lockstep" else 0) | (CAP_AUTH if self.key else 0) \
                | (CAP_HOLD if self.reset_mode == "hold" else 0)
            return Reply(REP_HELLO, req.seq, self._status_bits(), caps, self.watchdog, cpr)
        if req.flags & ~KNOWN_FLAGS:
            return self._error(req.seq, ERR_BAD_VALUE)      # a flag this device does not know
        if req.type == REQ_RESET:
            return self._reset(req, addr)
        if not self._homed:
            return self._error(req.seq, ERR_NOT_RESET)
        if addr != self._owner:
            self.stats["refused_owner"] += 1
            return self._error(req.seq, ERR_NOT_OWNER)
        if req.arg != self._session or req.seq <= self._last_seq:
            self.stats["replays"] += 1
            return self._error(req.seq, ERR_SESSION if req.arg != self._session else ERR_REPLAY)
        self._last_seq, self._owner_seen = req.seq, time.monotonic()
        if self.clock == "wall":
            self._advance(self._now())
        if req.type == REQ_READ:
            return self._state(req.seq, self.equipment.read())
        if req.type == REQ_WRITE:
            v = np.array([req.x0, req.x1])
            if not np.all(np.isfinite(v)):
                self._apply(np.zeros(2))      # a device refusing a command goes to safe output
                return self._error(req.seq, ERR_BAD_VALUE)
            self._last_write = self._t
            if not self._tripped:
                self._apply(v)
            status = self._status_bits()
            eq_status = getattr(self.equipment, "status", None)
            if isinstance(eq_status, (int, np.integer)):
                status |= int(eq_status) & 0xFFFF
            if self.da_range is not None and np.any(np.abs(v) > self.da_range):
                status |= STATUS_DA_SATURATED
            return Reply(REP_ACK, req.seq, status, self._session, self._t, (0, 0))
        if req.type == REQ_ADVANCE:
            if self.clock != "lockstep":
                return self._error(req.seq, ERR_UNSUPPORTED)
            if not math.isfinite(req.x0) or req.x0 - self._t > self.max_advance:
                return self._error(req.seq, ERR_BAD_VALUE)
            self._advance(req.x0)            # a past or repeated target is a no-op (idempotent)
            return self._reply(REP_ACK, req.seq)
        if req.type == REQ_RELEASE:
            self._apply(np.zeros(2))
            rep = self._reply(REP_ACK, req.seq)
            self._homed, self._owner, self._session, self._last_write = False, None, 0, None
            if self.reset_mode == "teleport":
                self._counters_homed = False    # as after power-up: the next RESET homes
            return rep
        return self._error(req.seq, ERR_UNSUPPORTED)   # unreachable: decode checks the type

    def owned_by_other(self, addr) -> bool:
        """True while another address holds the device: it has not released it, its watchdog
        has not zeroed the outputs, and it sent a valid request less than ``watchdog`` seconds
        ago (with the watchdog disabled only RELEASE frees the device)."""
        if self._owner is None or addr == self._owner or not self._homed:
            return False
        if self._tripped:
            return False
        if self.watchdog > 0 and time.monotonic() - self._owner_seen >= self.watchdog:
            return False
        return True

    def _reset(self, req, addr) -> Reply:
        if self.owned_by_other(addr):
            self.stats["refused_owner"] += 1
            return self._error(req.seq, ERR_NOT_OWNER)
        if addr == self._owner and self._homed and req.seq <= self._last_seq:
            self.stats["replays"] += 1
            return self._error(req.seq, ERR_REPLAY)
        q0 = (req.x0, req.x1) if req.flags & FLAG_Q0 else None
        if q0 is not None:
            cpr = self.equipment.counts_per_rev
            if not all(math.isfinite(x) and abs(x) * c / (2 * math.pi) < I32_MAX
                       for x, c in zip(q0, cpr)):
                return self._error(req.seq, ERR_BAD_VALUE)   # non-finite, or counts beyond i32
            if self.q_limits is not None and not all(
                    lo <= x <= hi for x, lo, hi in zip(q0, *self.q_limits)):
                return self._error(req.seq, ERR_BAD_VALUE)   # outside the joint limits
        seed = req.arg if req.flags & FLAG_SEED else None
        try:
            if self.reset_mode == "hold" and self._counters_homed:
                reading = self.equipment.rearm(seed=seed)    # the arm stays where it is
            else:
                reading = self.equipment.reset(q0=q0, seed=seed)
        except ViscoarmError:
            self._homed = False
            if self.reset_mode == "teleport":
                self._counters_homed = False
            return self._error(req.seq, ERR_BAD_VALUE)
        self._homed, self._owner, self._tripped, self._last_write = True, addr, False, None
        self._counters_homed = True
        self._session = secrets.randbits(32) or 1
        self._last_seq, self._owner_seen = req.seq, time.monotonic()
        self._t, self._volts, self._status = 0.0, np.zeros(2), 0
        self._t0_wall = time.perf_counter() - float(reading.t)
        self.commands.append((0.0, 0.0, 0.0))
        return self._state(req.seq, reading)

    # ---- loop ----
    def _send(self, rep, addr) -> None:
        if isinstance(rep, bytes):       # a refusal that goes out as it is (old version, no MAC)
            self._sendto(rep, addr)
            return
        try:
            pkt = encode_reply(rep, self.key)
        except PacketError:
            pkt = encode_reply(self._error(rep.seq, ERR_DEVICE), self.key)
        now = time.perf_counter()
        for delay, p in self.transport.plan(pkt, self._t):
            if delay > 0:
                self._n += 1
                heapq.heappush(self._sendq, (now + delay, self._n, p, addr))
            else:
                self._sendto(p, addr)

    def _sendto(self, pkt, addr) -> None:
        try:
            self._sock.sendto(pkt, addr)
        except OSError:
            pass     # the host went away; nothing to do at this end

    def serve(self, duration: float | None = None) -> None:
        """Serve until :meth:`stop` is called (from a thread or a signal handler) or ``duration``
        seconds have passed; then zero the outputs and close the equipment and socket."""
        end = math.inf if duration is None else time.perf_counter() + duration
        gc.freeze()      # startup objects leave the collector: no multi-ms full collections later
        try:
            while not self._stop.is_set() and time.perf_counter() < end:
                now = time.perf_counter()
                while self._sendq and self._sendq[0][0] <= now:
                    _, _, p, addr = heapq.heappop(self._sendq)
                    self._sendto(p, addr)
                wait = min(self.idle_step if self._homed else 0.05, end - now)
                if self._sendq:
                    wait = min(wait, self._sendq[0][0] - now)
                try:
                    r, _, _ = select.select([self._sock], [], [], max(wait, 0.0))
                except InterruptedError:
                    continue
                if self.clock == "wall" and self._homed:     # keep up with the wall clock
                    self._guard(self._advance, self._now())
                if not r:
                    continue
                try:
                    data, addr = self._sock.recvfrom(512)
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:
                    continue     # e.g. ICMP port unreachable from a client that left
                if self.transport.faults and self.transport.lose(
                        self._now() if self.clock == "wall" and self._homed else self._t):
                    continue
                rep = self._guard(self.handle_packet, data, addr)
                if rep is not None:
                    self._send(rep, addr)
        finally:
            self.close()

    def _guard(self, fn, *args):
        """Run a device action; a device failure becomes an ERROR reply, never a dead server."""
        try:
            return fn(*args)
        except Exception as exc:   # noqa: BLE001  (the server must survive any device failure)
            self.stats["errors"] += 1
            self._homed = False
            print(f"viscoarm device-sim: device failure, reset required: {exc!r}", file=sys.stderr)
            seq = peek_seq(args[0]) if fn == self.handle_packet else None
            if seq is None:
                return None
            return Reply(REP_ERROR, seq, self._status_bits(), ERR_DEVICE, self._t, (0, 0))

    def start(self) -> "DeviceServer":
        """Serve in a daemon thread (tests); returns self."""
        self._thread = threading.Thread(target=self.serve, name=f"device-server:{self.port}",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Ask the loop to end and wait for its thread (if started with :meth:`start`)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    def close(self) -> None:
        """Zero the outputs, close the equipment and the socket (idempotent)."""
        with self._close_lock:
            if self._sock.fileno() >= 0:
                self._close()

    def _close(self) -> None:
        try:
            if self._homed:
                self._apply(np.zeros(2))
        except Exception:   # noqa: BLE001
            pass
        try:
            self.equipment.close()
        except Exception:   # noqa: BLE001
            pass
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        self.close()


def _params_of(equipment):
    """The ``Params`` of an equipment or of the equipment it wraps (fault wrappers), or None."""
    for _ in range(5):
        params = getattr(equipment, "params", None)
        if params is not None and hasattr(params, "arm"):
            return params
        equipment = getattr(equipment, "inner", None)
        if equipment is None:
            return None
    return None
