"""Wire format of the UDP bridge (docs/PROTOCOL.md): layout, golden bytes, malformed packets."""
import math
import struct
import zlib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from viscoarm.equipment import packets as udp
from viscoarm.equipment.packets import (PACKET_SIZE, REP_STATE, REQ_HELLO, REQ_WRITE, PacketError,
                                        Reply, Request, decode_reply, decode_request,
                                        encode_reply, encode_request)
from viscoarm.equipment.udp import parse_device_url
from viscoarm.errors import ParameterError, ViscoarmError


def test_golden_bytes_match_protocol_doc():
    # the worked example of docs/PROTOCOL.md (version 3), byte for byte
    w = encode_request(Request(REQ_WRITE, 7, 0, 0x2A, 1.5, -0.25))
    assert w.hex(" ") == ("56 41 52 4d 03 04 00 00 07 00 00 00 2a 00 00 00 00 00 00 00 00 00 f8 3f "
                          "00 00 00 00 00 00 d0 bf 5b 08 f5 f2")
    r = encode_reply(Reply(REP_STATE, 7, 0, 0x2A, 0.07, (1304, -978)))
    assert r.hex(" ") == ("56 41 52 4d 03 82 00 00 07 00 00 00 2a 00 00 00 ec 51 b8 1e 85 eb b1 3f "
                          "18 05 00 00 2e fc ff ff 98 a8 31 8b")
    h = encode_request(Request(REQ_HELLO, 1))
    assert h[:12].hex(" ") == "56 41 52 4d 03 01 00 00 01 00 00 00"
    assert h[12:32] == bytes(20) and h[32:].hex(" ") == "56 72 19 28"
    key = bytes.fromhex("00112233445566778899aabbccddeeff")
    wa = encode_request(Request(REQ_WRITE, 7, 0, 0x2A, 1.5, -0.25), key)
    assert wa[:36] == w and wa[36:].hex(" ") == ("62 a9 c9 e6 52 d5 db 9e 92 8c c5 2a 5a cc 21 f7")


def test_layout_by_hand():
    """Decode the golden packet with an independent struct reading of the documented offsets,
    and the MAC with the standard library's hmac."""
    import hashlib
    import hmac
    w = encode_request(Request(REQ_WRITE, 7, 3, 9, 1.5, -0.25))
    assert len(w) == PACKET_SIZE == 36
    assert w[0:4] == b"VARM" and w[4] == 3 and w[5] == 0x04
    assert struct.unpack_from("<H", w, 6)[0] == 3
    assert struct.unpack_from("<I", w, 8)[0] == 7
    assert struct.unpack_from("<I", w, 12)[0] == 9
    assert struct.unpack_from("<d", w, 16)[0] == 1.5
    assert struct.unpack_from("<d", w, 24)[0] == -0.25
    assert struct.unpack_from("<I", w, 32)[0] == zlib.crc32(w[:32])
    r = encode_reply(Reply(REP_STATE, 7, 5, 0, 0.07, (1304, -978)))
    assert struct.unpack_from("<ii", r, 24) == (1304, -978)
    assert zlib.crc32(b"123456789") == 0xCBF43926       # the CRC the doc names
    key = b"k" * 32
    wa = encode_request(Request(REQ_WRITE, 7, 3, 9, 1.5, -0.25), key)
    assert len(wa) == udp.AUTH_PACKET_SIZE == 52
    assert wa[36:] == hmac.new(key, w, hashlib.sha256).digest()[:16]
    assert decode_request(wa, key) == decode_request(w)
    for bad_key, data in ((None, wa), (key, w), (b"j" * 32, wa)):
        with pytest.raises(udp.AuthError):
            decode_request(data, bad_key)


def _reseal(body32: bytes) -> bytes:
    return body32 + struct.pack("<I", zlib.crc32(body32))


@pytest.mark.parametrize("version", [1, 2])
def test_old_version_packets_are_refused_naming_both_versions(version):
    old_req = _reseal(b"VARM" + bytes([version]) + encode_request(Request(REQ_HELLO, 1))[5:32])
    with pytest.raises(udp.VersionError,
                       match=f"expected protocol version 3, got version {version}") as e:
        decode_request(old_req)
    assert e.value.version == version
    old = encode_reply(Reply(udp.REP_ERROR, 5, 0, udp.ERR_VERSION), version=version)
    assert old[4] == version and struct.unpack_from("<I", old, 12)[0] == udp.ERR_VERSION


@given(typ=st.sampled_from(udp.REQUEST_TYPES), seq=st.integers(0, 2**32 - 1),
       flags=st.integers(0, 2**16 - 1), arg=st.integers(0, 2**32 - 1),
       x0=st.floats(allow_nan=False), x1=st.floats(allow_nan=True))
@settings(max_examples=200, deadline=None)
def test_request_roundtrip(typ, seq, flags, arg, x0, x1):
    got = decode_request(encode_request(Request(typ, seq, flags, arg, x0, x1)))
    assert (got.type, got.seq, got.flags, got.arg, got.x0) == (typ, seq, flags, arg, x0)
    assert got.x1 == x1 or (math.isnan(x1) and math.isnan(got.x1))


@given(typ=st.sampled_from(udp.REPLY_TYPES), seq=st.integers(0, 2**32 - 1),
       status=st.integers(0, 2**16 - 1), t=st.floats(allow_nan=False),
       c=st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(-2**31, 2**31 - 1)))
@settings(max_examples=200, deadline=None)
def test_reply_roundtrip(typ, seq, status, t, c):
    got = decode_reply(encode_reply(Reply(typ, seq, status, 0, t, c)))
    assert got == Reply(typ, seq, status, 0, t, c)


@given(st.binary(max_size=80))
@settings(max_examples=500, deadline=None)
def test_random_bytes_raise_only_packet_error(data):
    for decode in (decode_request, decode_reply):
        try:
            decode(data)
        except PacketError as exc:
            assert isinstance(exc, ViscoarmError) and "\n" not in str(exc)


@given(st.integers(0, PACKET_SIZE - 1), st.integers(1, 255))
@settings(max_examples=200, deadline=None)
def test_any_single_byte_corruption_is_rejected(pos, xor):
    good = bytearray(encode_request(Request(REQ_WRITE, 42, 0, 0, 0.5, -0.5)))
    good[pos] ^= xor
    with pytest.raises(PacketError):
        decode_request(bytes(good))


@pytest.mark.parametrize("mutate, words", [
    (lambda b: b[:35], "36 bytes"),
    (lambda b: b + b"\0", "36 bytes"),
    (lambda b: b"XARM" + b[4:], "magic"),
    (lambda b: _reseal(b[:4] + b"\x04" + b[5:32]), "version"),
    (lambda b: b[:32] + b"\0\0\0\0", "CRC"),
])
def test_malformed_messages_name_the_problem(mutate, words):
    with pytest.raises(PacketError, match=words):
        decode_request(mutate(encode_request(Request(REQ_HELLO, 1))))


def test_request_decoder_refuses_replies_and_vice_versa():
    rep = encode_reply(Reply(REP_STATE, 1))
    with pytest.raises(PacketError, match="type"):
        decode_request(rep)
    with pytest.raises(PacketError, match="type"):
        decode_reply(encode_request(Request(REQ_HELLO, 1)))
    with pytest.raises(PacketError, match="bytes"):
        decode_reply("not bytes")


@pytest.mark.parametrize("req", [Request(0x7E, 1), Request(REQ_HELLO, 2**32),
                                 Request(REQ_HELLO, -1), Request(REQ_HELLO, 1, flags=2**16),
                                 Request(REQ_HELLO, 1.5)])
def test_encoder_refuses_fields_that_do_not_fit(req):
    with pytest.raises(PacketError):
        encode_request(req)


def test_reply_counts_outside_i32_refused():
    with pytest.raises(PacketError, match="counts1"):
        encode_reply(Reply(REP_STATE, 1, counts=(2**31, 0)))


@pytest.mark.parametrize("url", ["udp://127.0.0.1:9000", "udp://localhost:1", "udp://[::1]:65535"])
def test_url_ok(url):
    host, port = parse_device_url(url)
    assert port in (9000, 1, 65535) and host in ("127.0.0.1", "localhost", "::1")


@pytest.mark.parametrize("url", ["tcp://127.0.0.1:9000", "udp://127.0.0.1", "udp://127.0.0.1:0",
                                 "udp://127.0.0.1:70000", "127.0.0.1:9000", "udp://:9000",
                                 "udp://127.0.0.1:9000/path", "udp://127.0.0.1:x", 9000, ""])
def test_url_bad_is_one_line_parameter_error(url):
    with pytest.raises(ParameterError, match="device URL") as err:
        parse_device_url(url)
    assert "\n" not in str(err.value)


def test_loopback_only_switch(monkeypatch):
    monkeypatch.setenv("VISCOARM_LOOPBACK_ONLY", "1")
    with pytest.raises(ParameterError, match="loopback"):
        parse_device_url("udp://192.168.1.20:9000")
    assert parse_device_url("udp://127.0.0.2:9000") == ("127.0.0.2", 9000)
    monkeypatch.setenv("VISCOARM_LOOPBACK_ONLY", "0")
    assert parse_device_url("udp://192.168.1.20:9000") == ("192.168.1.20", 9000)
