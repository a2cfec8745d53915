"""The packets of the hardware bridge: wire format, encoder and decoder (no sockets here).

The wire format is specified in ``docs/PROTOCOL.md`` (version 3); this module is the reference
implementation of its codec (the transport is :mod:`.udp`). Every packet, in both directions, is
36 bytes, little-endian, with a CRC-32 at the end; a device configured with a shared key
(authentication) takes and sends 52-byte packets, the same 36 bytes followed by a 16-byte
HMAC-SHA256 tag::

    offset size  request (host -> device)        reply (device -> host)
     0     4     magic b"VARM"                    magic b"VARM"
     4     1     version = 3                      version = 3
     5     1     type (REQ_*, < 0x80)             type (REP_*, >= 0x80)
     6     2     flags u16                        status u16 (STATUS_* bits)
     8     4     seq u32                          seq u32 (echo of the request's)
    12     4     arg u32 (RESET: seed; others:    arg u32 (HELLO: capabilities; STATE, ACK:
                 the session id)                  the session id; ERROR: the error code)
    16     8     x0 f64                           t f64, device time [s]
    24     8     x1 f64                           counts1 i32, counts2 i32
    32     4     crc32 of bytes 0..31             crc32 of bytes 0..31
    36    16     (authenticated) HMAC-SHA256(key, bytes 0..35), first 16 bytes

Voltages, angles and times are IEEE-754 float64 so that the bridge is lossless (a simulated run
through it is bit-identical to the same run in process); a device with a single-precision FPU
converts once per packet.

Sessions: a RESET that the device accepts starts a session, whose id (a random nonzero u32) the
STATE reply carries in ``arg``; every later request of the session carries it in ``arg`` and a
sequence number above the previous request's. Packets of an older version (1, 2) are refused: a
device answers them with an ERROR reply of code :data:`ERR_VERSION` in the request's version (so
an old host can say why), a host refuses an old reply with a message naming both versions.

Reset semantics (version 3): a device that declares :data:`CAP_HOLD` in its HELLO reply (every
real arm; ``viscoarm device-sim --reset hold``) never moves the arm on RESET: its first RESET
after power-up homes the counters at q0, later ones keep them (q0 is then not used) and leave
the arm where it is; the host brings the arm to a run's start posture itself
(:mod:`viscoarm.loop.positioning`). Without it (``device-sim --reset teleport``, a simulation)
every RESET places the arm at rest at q0 and homes the counters there.

Semantics of the clock (see ``docs/PROTOCOL.md`` "Clocks"): a device either runs its own clock
(hardware; ``viscoarm device-sim --clock wall``) or advances only on ``ADVANCE`` requests
(``--clock lockstep``, simulated time).
"""
from __future__ import annotations

import hashlib
import hmac
import struct
import zlib
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError, ViscoarmError
from .protocol import STATUS_NOT_HOMED, STATUS_WATCHDOG  # noqa: F401 (part of the wire format)

MAGIC = b"VARM"
VERSION = 3
#: Older versions a device recognises to refuse them in their own layout (the layout is the
#: same; byte 4 differs).
OLD_VERSIONS = (1, 2)
PACKET_SIZE = 36
MAC_SIZE = 16
AUTH_PACKET_SIZE = PACKET_SIZE + MAC_SIZE
#: Shortest shared key accepted [bytes] (128 bits).
MIN_KEY_BYTES = 16
#: Largest key file read [bytes].
MAX_KEY_BYTES = 4096

# request types (host -> device)
REQ_HELLO = 0x01     # ask for counts per revolution, capabilities, watchdog
REQ_RESET = 0x02     # home at q0 = (x0, x1) [rad], reseed with arg; starts a session
REQ_READ = 0x03      # sample the encoders now
REQ_WRITE = 0x04     # apply voltages (x0, x1) [V] now; held until the next WRITE
REQ_ADVANCE = 0x05   # lockstep devices: run device time to x0 [s]
REQ_RELEASE = 0x06   # zero the outputs, end the session: the device is free for another host
REQUEST_TYPES = (REQ_HELLO, REQ_RESET, REQ_READ, REQ_WRITE, REQ_ADVANCE, REQ_RELEASE)
#: Requests that belong to a session (carry its id in ``arg``, need increasing seq).
SESSION_TYPES = (REQ_READ, REQ_WRITE, REQ_ADVANCE, REQ_RELEASE)

# reply types (device -> host)
REP_HELLO = 0x81     # arg = capability bits, t = watchdog timeout [s], counts = counts per rev
REP_STATE = 0x82     # t, counts sampled at t, status; arg = session id
REP_ACK = 0x83       # t, status, arg = session id; counts fields are 0 and carry nothing
REP_ERROR = 0x8F     # arg = ERR_* code; the request was not carried out
REPLY_TYPES = (REP_HELLO, REP_STATE, REP_ACK, REP_ERROR)

# request flags (bits 2..15 are reserved: a device refuses a request with one it does not know)
FLAG_Q0 = 1 << 0     # RESET: x0, x1 hold q0 (else the device's home posture)
FLAG_SEED = 1 << 1   # RESET: arg holds a seed (simulated devices)
KNOWN_FLAGS = FLAG_Q0 | FLAG_SEED

# capability bits (HELLO reply arg)
CAP_LOCKSTEP = 1 << 0   # device time advances only on ADVANCE (simulated time)
CAP_AUTH = 1 << 1       # every packet carries a MAC (the device has a shared key)
CAP_HOLD = 1 << 2       # RESET never moves the arm; the counters are homed once after power-up

# error codes (ERROR reply arg)
ERR_UNKNOWN_TYPE = 1
ERR_NOT_RESET = 2
ERR_BAD_VALUE = 3       # non-finite or out-of-range value, unknown flag
ERR_NOT_OWNER = 4       # another host owns the device
ERR_UNSUPPORTED = 5     # e.g. ADVANCE to a free-running device
ERR_DEVICE = 6          # the device failed to carry out the request
ERR_VERSION = 7         # protocol version not supported (sent in the request's version)
ERR_REPLAY = 8          # seq not above the session's last (a replay or a stale retransmission)
ERR_SESSION = 9         # arg is not the id of the current session
ERR_AUTH = 10           # authentication required, missing or wrong (sent unauthenticated)
ERROR_NAMES = {ERR_UNKNOWN_TYPE: "unknown request type", ERR_NOT_RESET: "device not reset",
               ERR_BAD_VALUE: "bad value in request", ERR_NOT_OWNER: "device owned by another host",
               ERR_UNSUPPORTED: "request not supported by this device",
               ERR_DEVICE: "device failed to carry out the request",
               ERR_VERSION: f"protocol version not supported (the device speaks version "
                            f"{VERSION})",
               ERR_REPLAY: "sequence number not above the session's last (replay refused)",
               ERR_SESSION: "not the current session (reset first)",
               ERR_AUTH: "authentication mismatch: the device and the host must use the same "
                         "key file (or neither)"}

_REQ = struct.Struct("<4sBBHIIdd")      # 32 bytes before the CRC
_REP = struct.Struct("<4sBBHIIdii")     # 32 bytes before the CRC
_CRC = struct.Struct("<I")
U32_MAX = 2**32 - 1
I32_MIN, I32_MAX = -2**31, 2**31 - 1


class PacketError(ViscoarmError):
    """A packet is malformed (size, magic, version, CRC, type or field value)."""


class VersionError(PacketError):
    """A well-formed packet of another protocol version (``version`` holds it)."""

    def __init__(self, message: str, version: int):
        super().__init__(message)
        self.version = version


class AuthError(PacketError):
    """A packet without the MAC a key requires, with a wrong one, or with one and no key."""


@dataclass(frozen=True)
class Request:
    """A decoded request (host -> device).

    Attributes
    ----------
    type : int
        One of ``REQ_*``.
    seq : int
        Sequence number (u32), echoed by the reply.
    flags : int
        ``FLAG_*`` bits (u16).
    arg : int
        u32 argument (RESET: seed; session requests: the session id).
    x0, x1 : float
        WRITE: voltages [V]; RESET: q0 [rad]; ADVANCE: x0 = device time [s].
    """

    type: int
    seq: int
    flags: int = 0
    arg: int = 0
    x0: float = 0.0
    x1: float = 0.0


@dataclass(frozen=True)
class Reply:
    """A decoded reply (device -> host).

    Attributes
    ----------
    type : int
        One of ``REP_*``.
    seq : int
        Sequence number of the request answered.
    status : int
        ``STATUS_*`` bits (u16).
    arg : int
        u32 (HELLO: capability bits; STATE, ACK: session id; ERROR: ``ERR_*`` code).
    t : float
        Device time [s] (HELLO: watchdog timeout [s], 0 = none).
    counts : tuple of int
        Encoder counts of (joint 1, joint 2) (HELLO: counts per revolution).
    """

    type: int
    seq: int
    status: int = 0
    arg: int = 0
    t: float = 0.0
    counts: tuple = (0, 0)


def load_key(path) -> bytes:
    """The shared key of a key file: its bytes without surrounding whitespace, at least
    :data:`MIN_KEY_BYTES` of them (e.g. ``head -c 32 /dev/urandom | xxd -p -c 64 > arm.key``).

    Raises
    ------
    ParameterError
        Missing, special, oversized or too short file (one line).
    """
    from ..fileio import read_input_bytes
    key = read_input_bytes(path, what="key file", kind="key", max_bytes=MAX_KEY_BYTES,
                           error=ParameterError).strip()
    if len(key) < MIN_KEY_BYTES:
        raise ParameterError(f"key file {path}: expected a key of at least {MIN_KEY_BYTES} bytes "
                             f"(e.g. 64 hex digits), got {len(key)}")
    return key


def _check_uint(name: str, value, bits: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not 0 <= value < 2**bits:
        raise PacketError(f"packet field {name}: expected an integer in [0, 2^{bits}), "
                          f"got {value!r}")
    return int(value)


def mac(key: bytes, body: bytes) -> bytes:
    """The 16-byte tag of a packet's first 36 bytes: HMAC-SHA256 truncated."""
    return hmac.new(key, body, hashlib.sha256).digest()[:MAC_SIZE]


def _seal(body: bytes, key: bytes | None, version: int = VERSION) -> bytes:
    body = body[:4] + bytes([version]) + body[5:]
    packet = body + _CRC.pack(zlib.crc32(body))
    return packet if key is None else packet + mac(key, packet)


def encode_request(req: Request, key: bytes | None = None) -> bytes:
    """Pack a :class:`Request` into its 36-byte wire form (52 with ``key``: MAC appended).

    Raises
    ------
    PacketError
        If a field does not fit its wire type (e.g. seq >= 2^32, unknown type).
    """
    if req.type not in REQUEST_TYPES:
        raise PacketError(f"request type: expected one of {REQUEST_TYPES}, got {req.type!r}")
    body = _REQ.pack(MAGIC, VERSION, req.type, _check_uint("flags", req.flags, 16),
                     _check_uint("seq", req.seq, 32), _check_uint("arg", req.arg, 32),
                     float(req.x0), float(req.x1))
    return _seal(body, key)


def encode_reply(rep: Reply, key: bytes | None = None, *, version: int = VERSION) -> bytes:
    """Pack a :class:`Reply` into its 36-byte wire form (52 with ``key``).

    ``version`` < :data:`VERSION` gives the packet an old host decodes (used only for the ERROR
    that refuses an old request).

    Raises
    ------
    PacketError
        If a field does not fit its wire type (e.g. counts outside the i32 range).
    """
    if rep.type not in REPLY_TYPES:
        raise PacketError(f"reply type: expected one of {REPLY_TYPES}, got {rep.type!r}")
    c1, c2 = (int(c) for c in rep.counts)
    for name, c in (("counts1", c1), ("counts2", c2)):
        if not I32_MIN <= c <= I32_MAX:
            raise PacketError(f"packet field {name}: expected a signed 32-bit integer, got {c}")
    body = _REP.pack(MAGIC, VERSION, rep.type, _check_uint("status", rep.status, 16),
                     _check_uint("seq", rep.seq, 32), _check_uint("arg", rep.arg, 32),
                     float(rep.t), c1, c2)
    return _seal(body, key, version)


def _open(data, kinds: tuple, what: str, key: bytes | None):
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise PacketError(f"{what}: expected bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) not in (PACKET_SIZE, AUTH_PACKET_SIZE):
        raise PacketError(f"{what}: expected {PACKET_SIZE} bytes ({AUTH_PACKET_SIZE} "
                          f"authenticated), got {len(data)}")
    if data[:4] != MAGIC:
        raise PacketError(f"{what}: expected magic {MAGIC!r}, got {data[:4]!r}")
    (crc,) = _CRC.unpack_from(data, 32)
    if zlib.crc32(data[:32]) != crc:
        raise PacketError(f"{what}: expected CRC-32 {zlib.crc32(data[:32]):#010x}, got {crc:#010x}")
    if data[4] != VERSION:
        raise VersionError(f"{what}: expected protocol version {VERSION}, got version {data[4]} "
                           f"(update the {'device firmware' if what == 'reply' else 'host'} or "
                           f"this viscoarm; docs/PROTOCOL.md)", data[4])
    if data[5] not in kinds:
        raise PacketError(f"{what} type: expected one of {[hex(k) for k in kinds]}, "
                          f"got {data[5]:#04x}")
    if len(data) == AUTH_PACKET_SIZE:
        if key is None:
            raise AuthError(f"{what}: expected an unauthenticated {PACKET_SIZE}-byte packet (no "
                            f"key configured), got an authenticated one")
        if not hmac.compare_digest(mac(key, data[:PACKET_SIZE]), data[PACKET_SIZE:]):
            raise AuthError(f"{what}: expected a MAC made with the shared key, got a wrong one")
    elif key is not None:
        raise AuthError(f"{what}: expected an authenticated {AUTH_PACKET_SIZE}-byte packet (a "
                        f"key is configured), got an unauthenticated one")
    return data


def decode_request(data, key: bytes | None = None) -> Request:
    """Unpack and validate a request; raises :class:`PacketError` (only) if malformed,
    :class:`VersionError` for another protocol version, :class:`AuthError` if the MAC is missing,
    wrong, or present without ``key``."""
    data = _open(data, REQUEST_TYPES, "request", key)
    _, _, typ, flags, seq, arg, x0, x1 = _REQ.unpack_from(data)
    return Request(typ, seq, flags, arg, x0, x1)


def decode_reply(data, key: bytes | None = None) -> Reply:
    """Unpack and validate a reply; raises :class:`PacketError` (only) if malformed (subclasses
    as :func:`decode_request`)."""
    data = _open(data, REPLY_TYPES, "reply", key)
    _, _, typ, status, seq, arg, t, c1, c2 = _REP.unpack_from(data)
    return Reply(typ, seq, status, arg, t, (c1, c2))


def peek_seq(data) -> int | None:
    """The seq field of a datagram that has the magic and a good CRC, whatever its version
    (to answer an old host), else None."""
    if not isinstance(data, (bytes, bytearray)) or len(data) < PACKET_SIZE \
            or data[:4] != MAGIC or zlib.crc32(data[:32]) != _CRC.unpack_from(data, 32)[0]:
        return None
    return struct.unpack_from("<I", data, 8)[0]
