"""The packets of the hardware bridge: wire format, encoder and decoder (no sockets here).

The wire format is specified in ``docs/PROTOCOL.md`` (version 1); this module is the reference
implementation of its codec (the transport is :mod:`.udp`). Every packet, in both directions, is 36 bytes, little-endian, with a CRC-32 at the
end::

    offset size  request (host -> device)        reply (device -> host)
     0     4     magic b"VARM"                    magic b"VARM"
     4     1     version = 1                      version = 1
     5     1     type (REQ_*, < 0x80)             type (REP_*, >= 0x80)
     6     2     flags u16                        status u16 (STATUS_* bits)
     8     4     seq u32                          seq u32 (echo of the request's)
    12     4     arg u32                          arg u32
    16     8     x0 f64                           t f64, device time [s]
    24     8     x1 f64                           counts1 i32, counts2 i32
    32     4     crc32 of bytes 0..31             crc32 of bytes 0..31

Voltages, angles and times are IEEE-754 float64 so that the bridge is lossless (a simulated run
through it is bit-identical to the same run in process); a device with a single-precision FPU
converts once per packet.

Semantics of the clock (see ``docs/PROTOCOL.md`` "Clocks"): a device either runs its own clock
(hardware; ``viscoarm device-sim --clock wall``) or advances only on ``ADVANCE`` requests
(``--clock lockstep``, simulated time). :meth:`UdpEquipment.wait_until` sends ``ADVANCE`` to a
lockstep device and paces by the host's wall clock (sleep then spin) for a free-running one, so
both the simulated-time runner and the real-time loop drive either kind unchanged.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

import numpy as np

from ..errors import ViscoarmError
from .protocol import STATUS_NOT_HOMED, STATUS_WATCHDOG  # noqa: F401 (part of the wire format)

MAGIC = b"VARM"
VERSION = 1
PACKET_SIZE = 36

# request types (host -> device)
REQ_HELLO = 0x01     # ask for counts per revolution, capabilities, watchdog
REQ_RESET = 0x02     # home at q0 = (x0, x1) [rad], reseed with arg; clears device faults
REQ_READ = 0x03      # sample the encoders now
REQ_WRITE = 0x04     # apply voltages (x0, x1) [V] now; held until the next WRITE
REQ_ADVANCE = 0x05   # lockstep devices: run device time to x0 [s]
REQUEST_TYPES = (REQ_HELLO, REQ_RESET, REQ_READ, REQ_WRITE, REQ_ADVANCE)

# reply types (device -> host)
REP_HELLO = 0x81     # arg = capability bits, t = watchdog timeout [s], counts = counts per rev
REP_STATE = 0x82     # t, counts sampled at t, status
REP_ACK = 0x83       # t, status; counts fields are 0 and carry nothing
REP_ERROR = 0x8F     # arg = ERR_* code; the request was not carried out
REPLY_TYPES = (REP_HELLO, REP_STATE, REP_ACK, REP_ERROR)

# request flags
FLAG_Q0 = 1 << 0     # RESET: x0, x1 hold q0 (else the device's home posture)
FLAG_SEED = 1 << 1   # RESET: arg holds a seed (simulated devices)

# capability bits (HELLO reply arg)
CAP_LOCKSTEP = 1 << 0   # device time advances only on ADVANCE (simulated time)

# error codes (ERROR reply arg)
ERR_UNKNOWN_TYPE = 1
ERR_NOT_RESET = 2
ERR_BAD_VALUE = 3       # non-finite or out-of-range value in the request
ERR_NOT_OWNER = 4       # another host owns the device (sent the last RESET)
ERR_UNSUPPORTED = 5     # e.g. ADVANCE to a free-running device
ERR_DEVICE = 6          # the device failed to carry out the request
ERROR_NAMES = {ERR_UNKNOWN_TYPE: "unknown request type", ERR_NOT_RESET: "device not reset",
               ERR_BAD_VALUE: "bad value in request", ERR_NOT_OWNER: "device owned by another host",
               ERR_UNSUPPORTED: "request not supported by this device",
               ERR_DEVICE: "device failed to carry out the request"}

_REQ = struct.Struct("<4sBBHIIdd")      # 32 bytes before the CRC
_REP = struct.Struct("<4sBBHIIdii")     # 32 bytes before the CRC
_CRC = struct.Struct("<I")
U32_MAX = 2**32 - 1
I32_MIN, I32_MAX = -2**31, 2**31 - 1


class PacketError(ViscoarmError):
    """A packet is malformed (size, magic, version, CRC, type or field value)."""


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
        u32 argument (RESET: seed).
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
        u32 (HELLO: capability bits; ERROR: ``ERR_*`` code).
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


def _check_uint(name: str, value, bits: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not 0 <= value < 2**bits:
        raise PacketError(f"packet field {name}: expected an integer in [0, 2^{bits}), "
                          f"got {value!r}")
    return int(value)


def _seal(body: bytes) -> bytes:
    return body + _CRC.pack(zlib.crc32(body))


def encode_request(req: Request) -> bytes:
    """Pack a :class:`Request` into its 36-byte wire form.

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
    return _seal(body)


def encode_reply(rep: Reply) -> bytes:
    """Pack a :class:`Reply` into its 36-byte wire form.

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
    return _seal(body)


def _open(data, kinds: tuple, what: str):
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise PacketError(f"{what}: expected bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) != PACKET_SIZE:
        raise PacketError(f"{what}: expected {PACKET_SIZE} bytes, got {len(data)}")
    if data[:4] != MAGIC:
        raise PacketError(f"{what}: expected magic {MAGIC!r}, got {data[:4]!r}")
    if data[4] != VERSION:
        raise PacketError(f"{what}: expected protocol version {VERSION}, got {data[4]}")
    (crc,) = _CRC.unpack_from(data, 32)
    if zlib.crc32(data[:32]) != crc:
        raise PacketError(f"{what}: expected CRC-32 {zlib.crc32(data[:32]):#010x}, got {crc:#010x}")
    if data[5] not in kinds:
        raise PacketError(f"{what} type: expected one of {[hex(k) for k in kinds]}, "
                          f"got {data[5]:#04x}")
    return data


def decode_request(data) -> Request:
    """Unpack and validate a request; raises :class:`PacketError` (only) if malformed."""
    data = _open(data, REQUEST_TYPES, "request")
    _, _, typ, flags, seq, arg, x0, x1 = _REQ.unpack_from(data)
    return Request(typ, seq, flags, arg, x0, x1)


def decode_reply(data) -> Reply:
    """Unpack and validate a reply; raises :class:`PacketError` (only) if malformed."""
    data = _open(data, REPLY_TYPES, "reply")
    _, _, typ, status, seq, arg, t, c1, c2 = _REP.unpack_from(data)
    return Reply(typ, seq, status, arg, t, (c1, c2))
