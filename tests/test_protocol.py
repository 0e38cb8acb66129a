"""Tests of the rig wire protocol (labkit/rig/protocol.py) and of its contract PROTOCOL.md."""

from __future__ import annotations

import ast
import math
import re
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from labkit.rig import protocol as P

DOC = Path(P.__file__).with_name("PROTOCOL.md")
CLASSES = list(P.MESSAGE_TYPES.values())
SETTINGS = settings(
    max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)


# ------------------------------------------------------------------------------------------
# strategies
# ------------------------------------------------------------------------------------------


def _field_strategy(f):
    if f.kind == "int":
        return st.integers(f.lo, f.hi)
    if f.kind == "fixed":
        return st.integers(f.lo, f.hi).map(lambda k, s=f.scale: k / s)
    if f.kind == "f32":
        lo = -P._F32_MAX if f.lo is None else f.lo
        return st.floats(
            min_value=lo,
            max_value=P._F32_MAX,
            exclude_min=f.lo_open,
            width=32,
            allow_nan=False,
            allow_infinity=False,
        )
    if f.kind == "bool":
        return st.booleans()
    if f.kind == "ref":
        return st.sampled_from(["down", "up"])
    if f.kind == "ref2":
        return st.sampled_from(list(P.DOUBLE_REFERENCES))
    if f.kind == "enum_type":
        return st.sampled_from(list(P.MsgType))
    if f.kind == "enum_reason":
        return st.sampled_from(list(P.NakReason))
    if f.kind == "faults":
        return st.integers(0, 0xFFFF).map(P.Fault)
    raise AssertionError(f.kind)


def message_strategy(cls):
    kwargs = {f.name: _field_strategy(f) for f in cls.FIELDS}
    if cls.FROZEN_LAYOUT:
        kwargs["protocol_version"] = st.integers(0, 255)
    return st.builds(cls, **kwargs)


any_message = st.sampled_from(CLASSES).flatmap(message_strategy)


# an independent, bit-by-bit CRC-16/CCITT-FALSE (no table) as an oracle
def crc_bitwise(data: bytes) -> int:
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def oracle(stream: bytes, max_frame: int = P.MAX_WIRE_LEN) -> list:
    """What a correct decoder yields for a whole stream: only pieces with a valid CRC."""
    out = []
    pieces = stream.split(b"\x00")[:-1]  # the tail is an unfinished frame
    for piece in pieces:
        if not piece or len(piece) > max_frame:
            continue
        try:
            body = P.cobs_decode(piece)
        except P.MalformedFrameError:
            continue
        if len(body) < 4 or crc_bitwise(body[:-2]) != int.from_bytes(body[-2:], "little"):
            continue
        try:
            out.append(P.decode_body(body))
        except P.FrameError:
            continue
    return out


def sample(seq=0, **kw):
    base = dict(
        t_us=1000 * seq,
        arm_counts=-3 * seq,
        pendulum_counts=1024 + seq,
        arm_velocity=0.25,
        pendulum_velocity=-1.5,
        voltage=0.123,
        faults=P.Fault(0),
    )
    base.update(kw)
    return P.Sample(seq=seq, **base)


# ------------------------------------------------------------------------------------------
# CRC and COBS
# ------------------------------------------------------------------------------------------


def test_crc_published_check_value():
    assert P.crc16(b"123456789") == 0x29B1
    assert P.crc16_reference(b"123456789") == 0x29B1
    assert crc_bitwise(b"123456789") == 0x29B1
    assert P.crc16(b"") == P.crc16_reference(b"") == 0xFFFF


@SETTINGS
@given(st.binary(max_size=300), st.binary(max_size=50))
def test_crc_implementations_agree(data, more):
    assert P.crc16(data) == P.crc16_reference(data) == crc_bitwise(data)
    # continuing a running CRC equals the CRC of the concatenation
    assert P.crc16(more, P.crc16(data)) == P.crc16(data + more)
    assert P.crc16_reference(more, P.crc16_reference(data)) == P.crc16(data + more)


# vectors from Cheshire & Baker's scheme as tabulated on Wikipedia ("Consistent Overhead Byte
# Stuffing", encoding examples 1-10)
COBS_VECTORS = [
    (b"\x00", b"\x01\x01"),
    (b"\x00\x00", b"\x01\x01\x01"),
    (b"\x00\x11\x00", b"\x01\x02\x11\x01"),
    (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
    (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
    (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
    (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255))),
    (bytes(range(0, 255)), b"\x01\xff" + bytes(range(1, 255))),
    (bytes(range(1, 256)), b"\xff" + bytes(range(1, 255)) + b"\x02\xff"),
    (bytes(range(2, 256)) + b"\x00", b"\xff" + bytes(range(2, 256)) + b"\x01\x01"),
    (bytes(range(3, 256)) + b"\x00\x01", b"\xfe" + bytes(range(3, 256)) + b"\x02\x01"),
]


@pytest.mark.parametrize(("raw", "encoded"), COBS_VECTORS)
def test_cobs_published_vectors(raw, encoded):
    assert P.cobs_encode(raw) == encoded
    assert P.cobs_decode(encoded) == raw


@SETTINGS
@given(st.binary(max_size=1200))
def test_cobs_round_trip(data):
    enc = P.cobs_encode(data)
    assert 0 not in enc
    assert P.cobs_decode(enc) == data
    assert len(enc) <= len(data) + 1 + len(data) // 254
    if len(data) <= 254:
        assert len(enc) == len(data) + 1


@SETTINGS
@given(st.binary(max_size=400))
def test_cobs_decode_garbage_raises_only_malformed(data):
    try:
        out = P.cobs_decode(data)
    except P.MalformedFrameError:
        return
    assert P.cobs_encode(out) == data or P.cobs_decode(P.cobs_encode(out)) == out


@pytest.mark.parametrize("bad", [b"", b"\x00", b"\x03\x11", b"\x02\x00", b"\x05\x11\x00\x22\x33"])
def test_cobs_decode_refuses_invalid(bad):
    with pytest.raises(P.MalformedFrameError, match="COBS"):
        P.cobs_decode(bad)


# ------------------------------------------------------------------------------------------
# message round trips and encoding errors
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
@SETTINGS
@given(data=st.data())
def test_round_trip_every_message_type(cls, data):
    msg = data.draw(message_strategy(cls))
    wire = P.encode(msg)
    assert wire.endswith(b"\x00") and 0 not in wire[:-1]
    assert len(wire) <= P.MAX_WIRE_LEN + 1
    body = P.encode_body(msg)
    assert len(body) == cls._PAYLOAD_SIZE + 4
    assert body[0] == (msg.protocol_version if cls.FROZEN_LAYOUT else P.PROTOCOL_VERSION)
    assert body[1] == cls.TYPE
    back = P.decode(wire)
    assert type(back) is cls
    assert back == msg
    assert P.decode(wire[:-1]) == msg
    assert P.encode(back) == wire
    assert P.FrameDecoder().feed(wire) == [msg]


def test_every_type_byte_has_one_class_and_commands_start_with_seq():
    assert set(P.MESSAGE_TYPES) == set(P.MsgType)
    for t, cls in P.MESSAGE_TYPES.items():
        assert cls.TYPE == t
        if t < 0x80:  # host to device: payload starts with seq:u16 (PROTOCOL.md section 3)
            assert (cls.FIELDS[0].name, cls.FIELDS[0].code) == ("seq", "H")
    assert P.MAX_BODY_LEN == 40  # DOUBLE_SAMPLE (version 1: 32, SAMPLE)
    assert P.MAX_WIRE_LEN == 41


def test_values_are_quantized_to_the_wire():
    msg = P.decode(P.encode(P.SetVoltage(seq=1, voltage=1.23449)))
    assert msg.voltage == 1.234
    msg = P.decode(P.encode(P.SetLimits(1, 5.0, 0.1, 3.0, 4.0, 0.2004)))
    assert msg.watchdog_timeout == 0.2
    assert msg.arm_angle_limit == float(np.float32(0.1)) != 0.1
    s = P.decode(P.encode(sample(3, faults=P.Fault.ARM_ANGLE | P.Fault.CLAMPED)))
    assert s.faults & P.LATCHING_FAULTS == P.Fault.ARM_ANGLE
    assert isinstance(s.faults, P.Fault)


BAD_VALUES = [
    (P.SetVoltage(1, 40.0), "SetVoltage.voltage.*-32.768 to 32.767 V.*int16 mV"),
    (P.SetVoltage(1, -32.7686), "SetVoltage.voltage"),
    (P.SetVoltage(1, float("nan")), "SetVoltage.voltage must be a finite number"),
    (P.SetVoltage(1, "1.5"), "SetVoltage.voltage must be a number in V, got '1.5'"),
    (P.SetVoltage(1, None), "SetVoltage.voltage must be a number"),
    (P.SetGains(1, 0, "2", 0, 0), "SetGains.kp2 must be a number"),
    (P.SetVoltage(70000, 1.0), "SetVoltage.seq.*0 to 65535"),
    (P.SetVoltage(-1, 1.0), "SetVoltage.seq"),
    (P.SetVoltage(1.5, 1.0), "SetVoltage.seq must be an integer"),
    (P.SetLimits(1, 0.0, 1, 1, 1, 0.2), "SetLimits.voltage_clamp.*0.001 to 65.535 V"),
    (P.SetLimits(1, 5.0, 0.0, 1, 1, 0.2), "SetLimits.arm_angle_limit .* must be > 0"),
    (P.SetLimits(1, 5.0, 1, -2, 1, 0.2), "SetLimits.arm_speed_limit"),
    (P.SetLimits(1, 5.0, 1, 1, math.inf, 0.2), "SetLimits.pendulum_speed_limit.*finite"),
    (P.SetLimits(1, 5.0, 1, 1, 1, 0.0004), "SetLimits.watchdog_timeout.*uint16 ms"),
    (P.SetLimits(1, 5.0, 1, 1, 1, 66.0), "SetLimits.watchdog_timeout"),
    (P.SetGains(1, 1e39, 0, 0, 0), "SetGains.kp1.*float32"),
    (P.SetGains(1, 0, 0, 0, float("nan")), "SetGains.kd2"),
    (P.SetGains(1, 0, 0, 0, 0, "upright"), "SetGains.theta2_reference must be 'down' or 'up'"),
    (P.SetController(1, 1), "SetController.enabled must be True or False"),
    (P.StartStream(1, 0), "StartStream.decimation.*1 to 65535"),
    (P.ZeroEncoders(1, arm="yes"), "ZeroEncoders.arm"),
    (P.Ack(1, 0x155), "Ack.command must be a MsgType or a type byte 0-255"),
    (P.Ack(1, "PING"), "Ack.command must be a MsgType"),
    (P.Nak(1, P.MsgType.PING, 99), "Nak.reason must be a NakReason"),
    (P.Nak(1, P.MsgType.PING, P.NakReason.BAD_VALUE, -1), "Nak.detail"),
    (P.Hello(1, protocol_version=256), "Hello.protocol_version"),
    (P.HelloReply(1, 1, 1, 0, 2048, 2048, 10.0, 50.0), "HelloReply.loop_rate"),
    (P.HelloReply(1, 1, 1, 500, 2048, 2048, 10.0, -1.0), "HelloReply.velocity_cutoff.*>= 0"),
    (sample(2**32), "Sample.seq.*4294967295"),
    (sample(1, arm_counts=2**31), "Sample.arm_counts"),
    (sample(1, voltage=33.0), "Sample.voltage"),
    (sample(1, faults=0x10000), "Sample.faults"),
    (sample(1, arm_velocity=True), "Sample.arm_velocity"),
]


def test_nak_of_an_unknown_type_byte_round_trips():
    # a device answers a type byte it does not know with NAK UNKNOWN_TYPE echoing that byte
    nak = P.Nak(4, 0x55, P.NakReason.UNKNOWN_TYPE, 0x55)
    back = P.decode(P.encode(nak))
    assert back == nak and back.command == 0x55 and not isinstance(back.command, P.MsgType)
    assert "0x55 (unknown type)" in P.describe_frame(nak)
    assert P.decode(P.encode(P.Ack(1, 2))).command is P.MsgType.PING


def test_numpy_scalars_are_accepted():
    msg = P.SetVoltage(np.int64(3), np.float32(1.5))
    assert P.decode(P.encode(msg)) == P.SetVoltage(3, 1.5)
    s = P.Sample(np.uint32(7), np.uint32(9), np.int32(-5), 0, np.float64(0.5), 0.0, 0.0)
    assert P.decode(P.encode(s)) == P.Sample(7, 9, -5, 0, 0.5, 0.0, 0.0)


@pytest.mark.parametrize(("msg", "pattern"), BAD_VALUES)
def test_out_of_range_values_name_the_field(msg, pattern):
    with pytest.raises(P.ProtocolError, match=pattern) as info:
        P.encode(msg)
    assert isinstance(info.value, ValueError)


def test_encode_refuses_non_messages():
    with pytest.raises(P.ProtocolError, match="not a protocol message"):
        P.encode("hello")


# ------------------------------------------------------------------------------------------
# decoding errors: each kind is recognised and counted
# ------------------------------------------------------------------------------------------


def _frame(body_without_crc: bytes) -> bytes:
    body = body_without_crc + P.crc16(body_without_crc).to_bytes(2, "little")
    return P.cobs_encode(body) + b"\x00"


def test_decode_errors_and_counters():
    good = P.encode(sample(5))
    body = P.encode_body(sample(5))
    bad_crc = P.cobs_encode(body[:-1] + bytes([body[-1] ^ 0x01])) + b"\x00"
    V = P.PROTOCOL_VERSION
    v1 = _frame(bytes([1]) + body[1:-2])  # a sample of a version-1 device
    unknown = _frame(bytes([V, 0x7E, 0, 0]))
    short = _frame(bytes([V, P.MsgType.PING, 0]))
    bad_bool = _frame(bytes([V, P.MsgType.SET_CONTROLLER, 1, 0, 2]))
    bad_ref = _frame(struct.pack("<BBHffffB", V, P.MsgType.SET_GAINS, 1, 0, 0, 0, 0, 7))
    bad_ref2 = _frame(struct.pack("<BBHffffffB", V, P.MsgType.SET_DOUBLE_GAINS, 1, *[0] * 6,
                                  4))
    bad_enum = _frame(bytes([V, P.MsgType.NAK, 1, 0, 0x7E, 0x63, 0, 0, 0, 0]))
    tiny = P.cobs_encode(b"\x01\x02") + b"\x00"
    cases = [
        (bad_crc, P.CrcError, "CRC mismatch", "bad_crc"),
        (v1, P.VersionError, "version 1; this host speaks version 2", "bad_version"),
        (unknown, P.MalformedFrameError, "unknown message type 0x7e", "malformed"),
        (short, P.MalformedFrameError, "Ping payload is 1 bytes, expected 2", "malformed"),
        (bad_bool, P.MalformedFrameError, "enabled", "malformed"),
        (bad_ref, P.MalformedFrameError, "theta2_reference", "malformed"),
        (bad_ref2, P.MalformedFrameError, "reference byte 4 is not 0 to 3", "malformed"),
        (bad_enum, P.MalformedFrameError, "unknown NAK reason 99", "malformed"),
        (tiny, P.MalformedFrameError, "shorter than 4", "malformed"),
        (b"\x05\x01\x00", P.MalformedFrameError, "COBS", "malformed"),
    ]
    for wire, exc, pattern, counter in cases:
        with pytest.raises(exc, match=pattern):
            P.decode(wire)
        dec = P.FrameDecoder()
        assert dec.feed(wire + good) == [sample(5)], counter
        stats = dec.stats()
        assert stats[counter] == 1, (counter, stats)
        assert dec.errors == 1 and stats["frames"] == 1


def test_frozen_hello_decodes_at_any_version():
    for version in (0, 1, 3, 255):
        wire = P.encode(P.Hello(seq=9, protocol_version=version))
        assert P.decode(wire) == P.Hello(seq=9, protocol_version=version)
        reply = P.HelloReply(9, 1, 2, 500, 2048, 4096, 10.0, 50.0, protocol_version=version)
        assert P.decode(P.encode(reply)).protocol_version == version
    # other types do not: a Ping of version 1 (or 3) is refused
    body = P.encode_body(P.Ping(seq=1))
    for version in (1, 3):
        with pytest.raises(P.VersionError):
            P.decode(_frame(bytes([version]) + body[1:-2]))


@SETTINGS
@given(any_message)
def test_single_bit_errors_in_the_body_always_fail_the_crc(msg):
    body = P.encode_body(msg)
    for i in range(len(body)):
        for bit in range(8):
            flipped = bytearray(body)
            flipped[i] ^= 1 << bit
            with pytest.raises(P.CrcError):
                P.decode_body(bytes(flipped))


@SETTINGS
@given(any_message, any_message)
def test_single_bit_flips_on_the_wire_are_detected(msg, nxt):
    wire = P.encode(msg)
    after = b"\x00" + P.encode(nxt)
    for i in range(len(wire)):
        for bit in range(8):
            flipped = bytearray(wire)
            flipped[i] ^= 1 << bit
            dec = P.FrameDecoder()
            out = dec.feed(b"\x00" + bytes(flipped) + after)
            # the corrupted frame never comes out; the next one always does (resync)
            assert out == [nxt], (i, bit, out)
            assert dec.errors >= 1, (i, bit)
            arr, others = P.FrameDecoder().feed_arrays(b"\x00" + bytes(flipped) + after)
            if isinstance(nxt, P.Sample):
                np.testing.assert_array_equal(arr, P.samples_to_array([nxt]))
                assert others == []
            else:
                assert len(arr) == 0 and others == [nxt]


# ------------------------------------------------------------------------------------------
# streams: garbage, corruption, chunking, oversize
# ------------------------------------------------------------------------------------------


def _overwrite(wire: bytes, edits: list[tuple[int, int]]) -> bytes:
    out = bytearray(wire)
    for pos, value in edits:
        out[pos % len(out)] = value
    return bytes(out)


stream_part = st.one_of(
    any_message.map(P.encode),
    st.binary(max_size=60),
    # a valid frame with a few bytes overwritten (delimiters included)
    st.builds(
        _overwrite,
        any_message.map(P.encode),
        st.lists(st.tuples(st.integers(0, 40), st.integers(0, 255)), min_size=1, max_size=3),
    ),
    # long runs of non-zero bytes (oversized frames)
    st.integers(34, 600).map(lambda n: bytes([0x5A]) * n),
)


def _chunks(stream: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(stream) + 1) for c in cuts})
    edges = [0, *points, len(stream)]
    return [stream[a:b] for a, b in zip(edges[:-1], edges[1:], strict=True)]


@SETTINGS
@given(st.binary(max_size=3000), st.lists(st.integers(0, 10**6), max_size=20))
def test_random_bytes_never_raise_and_are_all_counted(data, cuts):
    dec = P.FrameDecoder()
    out = []
    for chunk in _chunks(data, cuts):
        out += dec.feed(chunk)
        assert dec.stats()["buffered"] <= dec.max_frame
    assert out == oracle(data)
    assert all(isinstance(m, P.Message) for m in out)
    pieces = [p for p in data.split(b"\x00")[:-1] if p]
    tail = data.split(b"\x00")[-1]
    # every finished piece is either a frame or counted as exactly one error
    extra = 1 if len(tail) > dec.max_frame else 0  # an unfinished oversized tail
    assert dec.frames + dec.errors == len(pieces) + extra


@SETTINGS
@given(
    st.lists(st.tuples(st.booleans(), stream_part), max_size=25),
    st.lists(st.integers(0, 10**6), max_size=30),
)
def test_mixed_streams_yield_exactly_the_frames_with_valid_crc(parts, cuts):
    # parts optionally preceded by a lone delimiter (so corrupted frames often stand alone)
    stream = b"".join((b"\x00" if sep else b"") + part for sep, part in parts)
    whole = P.FrameDecoder()
    expected = whole.feed(stream)
    assert expected == oracle(stream)
    # any chunking gives the same messages and the same counters
    chunked = P.FrameDecoder()
    got = []
    for chunk in _chunks(stream, cuts):
        got += chunked.feed(chunk)
        assert chunked.stats()["buffered"] <= P.MAX_WIRE_LEN
    assert got == expected
    assert chunked.stats() == whole.stats()
    # the batched path agrees too
    batched = P.FrameDecoder()
    arrays, others = [], []
    for chunk in _chunks(stream, cuts):
        a, o = batched.feed_arrays(chunk)
        arrays.append(a)
        others += o
    samples = [m for m in expected if isinstance(m, P.Sample)]
    want = P.samples_to_array(samples)
    got_arr = np.concatenate(arrays)
    assert got_arr.dtype == P.SAMPLE_DTYPE
    np.testing.assert_array_equal(got_arr, want)
    assert others == [m for m in expected if not isinstance(m, P.Sample)]
    assert batched.stats() == whole.stats()


@SETTINGS
@given(st.binary(max_size=500), st.lists(any_message, min_size=1, max_size=8))
def test_resynchronizes_after_garbage(garbage, msgs):
    frames = b"".join(P.encode(m) for m in msgs)
    # with a delimiter after the garbage every frame comes out
    assert P.FrameDecoder().feed(garbage + b"\x00" + frames) == msgs
    # without one the garbage swallows at most the first frame
    out = P.FrameDecoder().feed(garbage + frames)
    assert out in (msgs, msgs[1:])


def test_oversized_frames_are_dropped_with_a_bounded_buffer():
    dec = P.FrameDecoder()
    junk = bytes([0x42]) * 10_000
    for i in range(0, len(junk), 7):
        assert dec.feed(junk[i : i + 7]) == []
        assert dec.stats()["buffered"] <= P.MAX_WIRE_LEN
    assert dec.oversized == 1
    assert dec.feed(b"\x00" + P.encode(sample(1))) == [sample(1)]
    # in one piece too, and a frame right after it is kept
    dec = P.FrameDecoder()
    assert dec.feed(junk + b"\x00" + P.encode(sample(2))) == [sample(2)]
    assert dec.oversized == 1 and dec.errors == 1
    # a smaller limit refuses a valid but longer frame
    small = P.FrameDecoder(max_frame=20)
    assert small.feed(P.encode(sample(3)) + P.encode(P.Ping(4))) == [P.Ping(4)]
    assert small.oversized == 1
    with pytest.raises(ValueError, match="max_frame"):
        P.FrameDecoder(max_frame=0)


def test_reset_drops_partial_frame():
    dec = P.FrameDecoder()
    wire = P.encode(sample(1))
    assert dec.feed(wire[:10]) == []
    dec.reset()
    assert dec.feed(wire[10:]) == []
    assert dec.malformed + dec.bad_crc == 1
    assert dec.feed(wire) == [sample(1)]


def test_repeated_delimiters_are_ignored():
    dec = P.FrameDecoder()
    assert dec.feed(b"\x00\x00\x00" + P.encode(sample(1)) + b"\x00\x00") == [sample(1)]
    assert dec.errors == 0


def test_feed_arrays_content_and_units():
    msgs = [sample(i, voltage=-1.5 + i / 1000, faults=P.Fault(i % 3)) for i in range(50)]
    wire = b"".join(P.encode(m) for m in msgs) + P.encode(P.Ack(3, P.MsgType.PING))
    arr, others = P.FrameDecoder().feed_arrays(wire)
    assert others == [P.Ack(3, P.MsgType.PING)]
    assert len(arr) == 50
    np.testing.assert_array_equal(arr["seq"], np.arange(50))
    np.testing.assert_array_equal(arr["arm_counts"], -3 * np.arange(50))
    np.testing.assert_allclose(arr["voltage"], -1.5 + np.arange(50) / 1000, atol=1e-12)
    np.testing.assert_array_equal(arr["faults"], np.arange(50) % 3)
    # corrupted sample frames (same length, a payload byte changed) are counted, not returned
    dec = P.FrameDecoder()
    bad = []
    for m in msgs[:5]:
        body = bytearray(P.encode_body(m))
        body[2] ^= 0x40  # seq changed, CRC left as it was
        bad.append(P.cobs_encode(bytes(body)) + b"\x00")
    arr, others = dec.feed_arrays(b"".join(bad) + P.encode(msgs[5]))
    assert dec.bad_crc == 5 and dec.frames == 1 and others == []
    np.testing.assert_array_equal(arr, P.samples_to_array([msgs[5]]))
    empty, none = P.FrameDecoder().feed_arrays(b"")
    assert empty.shape == (0,) and empty.dtype == P.SAMPLE_DTYPE and none == []


# ------------------------------------------------------------------------------------------
# PROTOCOL.md agrees with the code
# ------------------------------------------------------------------------------------------

TYPE_NAMES = {"u8": "B", "u16": "H", "u32": "I", "i16": "h", "i32": "i", "f32": "f"}


def _doc() -> str:
    return DOC.read_text(encoding="utf-8")


def test_doc_message_table_matches_code():
    rows = re.findall(
        r"^\| (0x[0-9A-F]{2}) \| (\w+) \| (\w+) \| (H>D|D>H) \| (\d+) \|", _doc(), re.M
    )
    assert len(rows) == len(P.MsgType)
    for code, name, cls_name, direction, size in rows:
        t = P.MsgType(int(code, 16))
        cls = P.MESSAGE_TYPES[t]
        assert (t.name, cls.__name__) == (name, cls_name)
        assert direction == ("H>D" if t < 0x80 else "D>H")
        assert int(size) == cls._PAYLOAD_SIZE, name


def test_doc_layouts_match_code():
    doc = _doc()
    sections = re.findall(r"^### (0x[0-9A-F]{2}) (\w+) \((\w+)\)\n(.*?)(?=^#)", doc, re.M | re.S)
    assert {int(c, 16) for c, *_ in sections} == {int(t) for t in P.MsgType}
    for code, name, cls_name, text in sections:
        cls = P.MESSAGE_TYPES[P.MsgType(int(code, 16))]
        assert (cls.TYPE.name, cls.__name__) == (name, cls_name)
        rows = re.findall(r"^\| (\d+) \| (\w+) \| (\w+) \| ([^|]+) \|", text, re.M)
        assert len(rows) == len(cls.FIELDS), name
        offset = 0
        for (off, field, typ, unit), f in zip(rows, cls.FIELDS, strict=True):
            assert (int(off), field, TYPE_NAMES[typ]) == (offset, f.name, f.code), name
            want_unit = {"V": "mV", "s": "ms"}[f.unit] if f.kind == "fixed" else f.unit or "-"
            assert unit.strip() == want_unit, (name, field)
            offset += struct.calcsize("<" + f.code)


def test_doc_fault_and_reason_tables_match_code():
    doc = _doc()
    faults = re.findall(r"^\| (\d+) \| (0x[0-9A-F]{4}) \| (\w+) \| (yes|no) \|", doc, re.M)
    assert [(int(b), int(m, 16), n) for b, m, n, _ in faults] == [
        (f.value.bit_length() - 1, f.value, f.name) for f in P.Fault
    ]
    latching = sum(int(m, 16) for _, m, _, yes in faults if yes == "yes")
    assert latching == P.LATCHING_FAULTS
    reasons = re.findall(r"^\| (\d+) \| ([A-Z_]+) \|", doc, re.M)
    assert [(int(c), n) for c, n in reasons] == [(r.value, r.name) for r in P.NakReason]


def test_doc_numbers_match_code():
    doc = _doc()
    assert "check value **0x29B1**" in doc and P.crc16(b"123456789") == 0x29B1
    assert f"The longest body is {P.MAX_BODY_LEN} bytes" in doc
    assert f"valid wire frame is {P.MAX_WIRE_LEN} bytes" in doc
    assert f"a sample frame is {len(P.encode(sample(1)))} bytes on the wire" in doc
    double = P.DoubleSample(1, 2, 3, 4, 5, 0.5, 0.25, 1.0, 0.5)
    assert f"DOUBLE_SAMPLE frame is {len(P.encode(double))} bytes" in doc
    assert f"# labkit rig protocol, version {P.PROTOCOL_VERSION}" in doc
    assert f"watchdog {round(P.DEFAULT_WATCHDOG_TIMEOUT * 1000)} ms" in doc
    assert f"voltage clamp {P.DEFAULT_VOLTAGE_CLAMP:g} V" in doc
    assert f"PING every {round(P.KEEPALIVE_INTERVAL * 1000)} ms" in doc
    lo, hi = P.WATCHDOG_RANGE
    assert f"must include\n  {round(lo * 1000)} to {round(hi * 1000)} ms" in doc


def _message_from_call(text: str) -> P.Message:
    """Build a message from a constructor call written in the doc (literals and enums only)."""
    call = ast.parse(text, mode="eval").body
    assert isinstance(call, ast.Call) and not call.args
    cls = getattr(P, call.func.id)
    kwargs = {}
    for kw in call.keywords:
        node = kw.value
        if isinstance(node, ast.Attribute):
            assert node.value.id in {"MsgType", "NakReason", "Fault"}
            kwargs[kw.arg] = getattr(getattr(P, node.value.id), node.attr)
        else:
            kwargs[kw.arg] = ast.literal_eval(node)
    return cls(**kwargs)


def test_doc_worked_examples_are_generated_by_the_code():
    doc = _doc()
    section = doc[doc.index("## 11. Worked examples") : doc.index("## 12.")]
    blocks = re.findall(r"```text\n(.*?)\n```", section, re.S)
    assert len(blocks) >= 6
    kinds = set()
    for block in blocks:
        msg = _message_from_call(block.splitlines()[0])
        assert P.describe_frame(msg) == block
        wire_hex = re.search(r"wire \(COBS \+ 0x00\): ([0-9a-f ]+)$", block).group(1)
        assert P.decode(bytes.fromhex(wire_hex)) == msg
        kinds.add(type(msg))
    assert {P.Hello, P.HelloReply, P.Sample, P.Ack, P.Nak} <= kinds


def test_describe_frame_covers_every_type():
    msgs = [
        P.Hello(1),
        P.Ping(2),
        P.SetController(3, True),
        P.StartStream(4, 2),
        P.StopStream(5),
        P.ZeroEncoders(6, arm=True, pendulum=False),
        P.ResetFault(7),
        sample(1, faults=P.Fault.ARM_ANGLE | P.Fault.WATCHDOG),
        P.Hello(1, protocol_version=3),
    ]
    for msg in msgs:
        text = P.describe_frame(msg)
        assert _message_from_call(text.splitlines()[0]) == msg
        assert text.splitlines()[-1].endswith(P.encode(msg).hex(" "))
