"""The rig's wire protocol: binary frames between the host (labkit) and the rig's firmware.

This module is the executable form of ``labkit/rig/PROTOCOL.md``, the contract a lab's own
firmware implements. It holds pure functions only (no serial port, no clock, no threads):
the host driver (:mod:`labkit.rig.serial`) and the firmware emulator share it, so both ends
encode and decode the same bytes.

Frame format (every message, both directions)::

    body  = version:u8  type:u8  payload (fixed size per type)  crc:u16
    wire  = COBS(body)  0x00

* All multi-byte fields are little-endian (``struct`` format ``<``).
* ``crc`` is CRC-16/CCITT-FALSE (called CRC-16/IBM-3740 in Greg Cook's catalogue of
  parametrised CRC algorithms: width 16, poly 0x1021, init 0xFFFF, not reflected,
  xorout 0x0000, check value 0x29B1 for the ASCII bytes ``123456789``) over ``version``,
  ``type`` and ``payload``; it is sent little-endian like every other field.
* COBS is Consistent Overhead Byte Stuffing (S. Cheshire and M. Baker, "Consistent Overhead
  Byte Stuffing", IEEE/ACM Transactions on Networking 7(2):159-172, 1999): the encoded body
  holds no 0x00 byte, so 0x00 delimits frames and a receiver resynchronizes at the next 0x00
  after any garbage. For bodies up to 254 bytes (all of ours) the overhead is exactly 1 byte.

Messages are frozen dataclasses (:class:`Hello`, :class:`Sample`, ...) whose fields are in SI
units (V, rad, rad/s, s) except encoder counts, sequence numbers and the microsecond time
stamp; :func:`encode` quantizes them to the wire encoding and raises :class:`ProtocolError`
naming the field when a value does not fit. :func:`decode` parses one frame;
:class:`FrameDecoder` parses a byte stream fed in arbitrary chunks and counts what it drops.
:meth:`FrameDecoder.feed_arrays` is the batched path for the 1 kHz sample stream (samples as
one NumPy structured array).

Version 2 (:data:`PROTOCOL_VERSION`) added the double pendulum without changing a layout of
version 1: :class:`SetDoubleGains` (the six-state law), :class:`GetCapabilities` and its reply
:class:`Capabilities` (how many links the device has: HELLO_REPLY is frozen),
:class:`DoubleSample` and the NAK reason ``LINKS``; :func:`version_mismatch` is the one-line
error of a device of another version.
"""

from __future__ import annotations

import binascii
import enum
import math
import struct
from dataclasses import dataclass, fields
from numbers import Real
from typing import Any, ClassVar

import numpy as np

from . import spec as _spec

__all__ = [
    "DEFAULT_VOLTAGE_CLAMP",
    "DEFAULT_WATCHDOG_TIMEOUT",
    "HELLO_RETRY_INTERVAL",
    "HELLO_TIMEOUT",
    "DEFAULT_LIMITS",
    "KEEPALIVE_INTERVAL",
    "LATCHING_FAULTS",
    "MAX_BODY_LEN",
    "MAX_WIRE_LEN",
    "MESSAGE_TYPES",
    "PROTOCOL_VERSION",
    "REPLY_TIMEOUT",
    "SAMPLE_DTYPE",
    "WATCHDOG_RANGE",
    "Ack",
    "CrcError",
    "Fault",
    "FrameDecoder",
    "FrameError",
    "Hello",
    "HelloReply",
    "MalformedFrameError",
    "Message",
    "MsgType",
    "DOUBLE_REFERENCES",
    "DOUBLE_SAMPLE_DTYPE",
    "Capabilities",
    "DoubleSample",
    "GetCapabilities",
    "SetDoubleGains",
    "REPLY_TYPES",
    "version_mismatch",
    "Nak",
    "NakReason",
    "Ping",
    "ProtocolError",
    "ResetFault",
    "Sample",
    "SetController",
    "SetGains",
    "SetLimits",
    "SetVoltage",
    "StartStream",
    "StopStream",
    "VersionError",
    "ZeroEncoders",
    "cobs_decode",
    "cobs_encode",
    "crc16",
    "crc16_reference",
    "decode",
    "decode_body",
    "describe_frame",
    "encode",
    "encode_body",
    "samples_to_array",
]

#: Protocol version carried in byte 0 of every frame body. Version 2 added the double
#: pendulum (PROTOCOL.md section 13): the six-gain SET_DOUBLE_GAINS, GET_CAPABILITIES and its
#: reply CAPABILITIES (how many links the device has), DOUBLE_SAMPLE and NAK reason LINKS;
#: every message of version 1 keeps its layout.
PROTOCOL_VERSION = 2

#: Voltage clamp a device applies after power-up and after every :class:`Hello`, in V (+-)
#: (the rig's specification, :data:`labkit.rig.spec.SERIAL_VOLTAGE_CLAMP`).
DEFAULT_VOLTAGE_CLAMP = _spec.SERIAL_VOLTAGE_CLAMP
#: Watchdog timeout a device applies after power-up and after every :class:`Hello`, in s.
DEFAULT_WATCHDOG_TIMEOUT = _spec.WATCHDOG_TIMEOUT
#: Watchdog timeouts every device must accept, in s (inclusive range).
WATCHDOG_RANGE = _spec.WATCHDOG_RANGE
#: Recommended interval between host keepalives (:class:`Ping`), in s (a quarter of the
#: default watchdog timeout, so three lost pings in a row are survived).
KEEPALIVE_INTERVAL = _spec.KEEPALIVE_INTERVAL
#: Time within which a device answers a command, in s; labkit's host waits this long.
REPLY_TIMEOUT = 0.1
#: The host resends HELLO this often (s) until a reply or ``HELLO_TIMEOUT`` (s) has passed.
HELLO_RETRY_INTERVAL = 0.25
HELLO_TIMEOUT = 3.0

#: The firmware's safe default limits, restored on every HELLO (PROTOCOL.md section 7):
#: arm angle (rad), arm speed and pendulum speed (rad/s); :data:`labkit.rig.spec.DEFAULT_LIMITS`.
DEFAULT_LIMITS: dict[str, float] = dict(_spec.DEFAULT_LIMITS)


# --------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------


class ProtocolError(ValueError):
    """A value that cannot be encoded, or bytes that are not a valid frame."""


class FrameError(ProtocolError):
    """Bytes that are not a valid frame (base class of the decoding errors)."""


class CrcError(FrameError):
    """The CRC-16 of a frame body does not match its contents."""


class VersionError(FrameError):
    """A frame of a protocol version this module does not speak."""


class MalformedFrameError(FrameError):
    """Invalid COBS, a frame too short or too long, an unknown type or a bad field value."""


# --------------------------------------------------------------------------------------
# CRC-16/CCITT-FALSE and COBS
# --------------------------------------------------------------------------------------


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16_reference(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of ``data``, table-driven, one byte at a time.

    The reference implementation for firmware authors (it is the usual 256-entry table
    algorithm, a few lines of C). Parameters: poly 0x1021, init 0xFFFF, no reflection,
    xorout 0; ``crc16_reference(b"123456789") == 0x29B1``.

    Parameters
    ----------
    data : bytes
        The bytes to checksum.
    crc : int, optional
        Running CRC to continue from (``0xFFFF`` starts a new one).

    Returns
    -------
    int
        The CRC, 0 to 0xFFFF.
    """
    table = _CRC_TABLE
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ table[(crc >> 8) ^ byte]
    return crc


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (fast path, same result as :func:`crc16_reference`).

    Uses :func:`binascii.crc_hqx` (poly 0x1021, not reflected, no final xor) started at
    0xFFFF, which is exactly CRC-16/CCITT-FALSE; a test checks both implementations against
    each other and against the published check value 0x29B1.

    Parameters
    ----------
    data : bytes
        The bytes to checksum.
    crc : int, optional
        Running CRC to continue from (``0xFFFF`` starts a new one).

    Returns
    -------
    int
        The CRC, 0 to 0xFFFF.
    """
    return binascii.crc_hqx(data, crc)


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data`` (Cheshire and Baker 1999); the result holds no 0x00 byte.

    Each run of up to 254 non-zero bytes is preceded by a code byte ``len(run) + 1``; a code
    below 0xFF stands for the run followed by one zero, 0xFF for 254 bytes without a zero.
    The frame delimiter 0x00 is *not* appended here.

    Parameters
    ----------
    data : bytes
        Any bytes (may be empty).

    Returns
    -------
    bytes
        The encoded bytes, ``len(data) + 1`` long for inputs of up to 254 bytes.
    """
    out = bytearray()
    runs = bytes(data).split(b"\x00")
    last = len(runs) - 1
    for k, run in enumerate(runs):
        blocks = False
        while len(run) >= 254:
            out.append(0xFF)
            out += run[:254]
            run = run[254:]
            blocks = True
        if k == last and blocks and not run:
            break  # data ends with a full 254-byte block: no trailing code (canonical form)
        out.append(len(run) + 1)
        out += run
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Decode COBS-encoded ``data`` (without the 0x00 delimiter).

    Parameters
    ----------
    data : bytes
        Encoded bytes as produced by :func:`cobs_encode`.

    Returns
    -------
    bytes
        The original bytes.

    Raises
    ------
    MalformedFrameError
        If ``data`` is empty, holds a 0x00 byte, or a code byte points past its end.
    """
    n = len(data)
    if n == 0:
        raise MalformedFrameError("COBS: empty input")
    out = bytearray()
    i = 0
    while i < n:
        code = data[i]
        if code == 0:
            raise MalformedFrameError(f"COBS: 0x00 byte at offset {i}")
        end = i + code
        if end > n:
            raise MalformedFrameError(
                f"COBS: code byte {code} at offset {i} points past the end ({n} bytes)"
            )
        block = data[i + 1 : end]
        if 0 in block:
            raise MalformedFrameError(f"COBS: 0x00 byte in block at offset {i}")
        out += block
        if code != 0xFF and end < n:
            out.append(0)
        i = end
    return bytes(out)


# --------------------------------------------------------------------------------------
# Enumerations
# --------------------------------------------------------------------------------------


class MsgType(enum.IntEnum):
    """Type byte of a frame. Bit 7 set: device to host; clear: host to device."""

    HELLO = 0x01
    PING = 0x02
    SET_GAINS = 0x03
    SET_CONTROLLER = 0x04
    SET_VOLTAGE = 0x05
    SET_LIMITS = 0x06
    START_STREAM = 0x07
    STOP_STREAM = 0x08
    ZERO_ENCODERS = 0x09
    RESET_FAULT = 0x0A
    SET_DOUBLE_GAINS = 0x0B
    GET_CAPABILITIES = 0x0C
    HELLO_REPLY = 0x81
    ACK = 0x82
    NAK = 0x83
    SAMPLE = 0x84
    CAPABILITIES = 0x85
    DOUBLE_SAMPLE = 0x86


class NakReason(enum.IntEnum):
    """Why a device refused a command (:class:`Nak`); ``detail`` says more."""

    UNKNOWN_TYPE = 1  #: type byte unknown to the firmware; detail = the type byte
    BAD_LENGTH = 2  #: payload size wrong for the type; detail = the received payload size
    BAD_VALUE = 3  #: a field out of the device's range; detail = field index (0 = seq)
    FAULT_ACTIVE = 4  #: refused while a latched fault is set; detail = the fault flags
    BAD_STATE = 5  #: not allowed now (e.g. zeroing encoders with the controller on)
    VERSION = 6  #: frame version differs from the device's; detail = device version
    LINKS = 7  #: the command is for a rig with another number of links; detail = the device's


class Fault(enum.IntFlag):
    """Fault and status flags of a :class:`Sample` (u16 bitfield).

    Bits 0-6 *latch*: once set they stay set, with the motor at 0 V and the controller off,
    until a :class:`ResetFault` succeeds. Bits 8-9 are status of the current loop only.
    Bits 7 and 10-15 are reserved (sent as 0, ignored by the host).
    """

    WATCHDOG = 1 << 0  #: no valid frame for the watchdog timeout while the output was enabled
    ARM_ANGLE = 1 << 1  #: |arm angle| exceeded the arm angle limit
    ARM_SPEED = 1 << 2  #: |arm velocity| exceeded the arm speed limit
    PENDULUM_SPEED = 1 << 3  #: |pendulum velocity| exceeded the pendulum speed limit
    ENCODER = 1 << 4  #: encoder error (quadrature error or an impossible jump)
    DRIVER = 1 << 5  #: motor driver fault (over-current, over-temperature, supply)
    ESTOP = 1 << 6  #: hardware emergency stop pressed
    CLAMPED = 1 << 8  #: status: the requested voltage exceeded the clamp and was limited
    OVERRUN = 1 << 9  #: status: the control loop missed its deadline in this sample period


#: The latching fault bits (0-6).
LATCHING_FAULTS = Fault(0x7F)


# --------------------------------------------------------------------------------------
# Field codecs
# --------------------------------------------------------------------------------------

_F32_MAX = float(np.finfo(np.float32).max)


class _Field:
    """How one dataclass field maps to a struct code (name, unit, scale, allowed range)."""

    __slots__ = ("name", "code", "kind", "unit", "scale", "lo", "hi", "lo_open")

    def __init__(self, name, code, kind, unit="", scale=1, lo=None, hi=None, lo_open=False):
        self.name = name
        self.lo_open = lo_open  # f32 only: lower bound exclusive (x > lo) or inclusive
        self.code = code
        # "int", "fixed", "f32", "bool", "ref", "ref2", "enum_type", "enum_reason", "faults"
        self.kind = kind
        self.unit = unit
        self.scale = scale
        if kind in ("int", "fixed"):
            size = struct.calcsize("<" + code)
            signed = code.islower()
            ilo = -(1 << (8 * size - 1)) if signed else 0
            ihi = (1 << (8 * size - 1)) - 1 if signed else (1 << (8 * size)) - 1
            self.lo = ilo if lo is None else lo
            self.hi = ihi if hi is None else hi
        else:
            self.lo, self.hi = lo, hi


def _int_type_name(code: str) -> str:
    bits = struct.calcsize("<" + code) * 8
    return f"int{bits}" if code.islower() else f"uint{bits}"


def _wire_range_text(f: _Field) -> str:
    if f.kind == "fixed":
        wire_unit = {"V": "mV", "s": "ms"}[f.unit]
        return (
            f"{f.lo / f.scale:g} to {f.hi / f.scale:g} {f.unit} "
            f"(sent as {_int_type_name(f.code)} {wire_unit})"
        )
    return f"an integer from {f.lo} to {f.hi} ({_int_type_name(f.code)})"


def _to_wire(cls_name: str, f: _Field, value: Any) -> Any:
    where = f"{cls_name}.{f.name}"
    kind = f.kind
    if kind in ("int", "fixed"):
        if kind == "int":
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ProtocolError(f"{where} must be an integer, got {value!r}")
            raw = int(value)
        else:
            if isinstance(value, bool) or not isinstance(value, Real):
                raise ProtocolError(f"{where} must be a number in {f.unit}, got {value!r}")
            x = float(value)
            if not math.isfinite(x):
                raise ProtocolError(f"{where} must be a finite number in {f.unit}, got {value!r}")
            raw = round(x * f.scale)
        if not f.lo <= raw <= f.hi:
            shown = f"{value!r} {f.unit}".rstrip()
            raise ProtocolError(
                f"{where} = {shown} does not fit the wire encoding: must be {_wire_range_text(f)}"
            )
        return raw
    if kind == "f32":
        if isinstance(value, bool) or not isinstance(value, Real):
            raise ProtocolError(f"{where} must be a number in {f.unit}, got {value!r}")
        x = float(value)
        if not math.isfinite(x) or abs(x) > _F32_MAX:
            raise ProtocolError(
                f"{where} = {value!r} does not fit the wire encoding: must be a finite "
                f"float32 (|x| <= {_F32_MAX:.4g}) in {f.unit}"
            )
        if f.lo is not None and not (x > f.lo if f.lo_open else x >= f.lo):
            op = ">" if f.lo_open else ">="
            raise ProtocolError(f"{where} = {value!r} {f.unit} must be {op} {f.lo:g} {f.unit}")
        return x
    if kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise ProtocolError(f"{where} must be True or False, got {value!r}")
        return int(bool(value))
    if kind == "ref":
        if value not in _REFS:
            raise ProtocolError(f"{where} must be 'down' or 'up', got {value!r}")
        return _REFS[value]
    if kind == "ref2":
        if not isinstance(value, str) or value not in DOUBLE_REFERENCES:
            raise ProtocolError(f"{where} must be one of {', '.join(DOUBLE_REFERENCES)} (the "
                                f"double pendulum's equilibria), got {value!r}")
        return DOUBLE_REFERENCES[value]
    if kind == "enum_type":
        # any type byte: a NAK UNKNOWN_TYPE echoes a type byte the device does not know
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not (
            0 <= int(value) <= 255
        ):
            raise ProtocolError(f"{where} must be a MsgType or a type byte 0-255, got {value!r}")
        return int(value)
    if kind == "enum_reason":
        try:
            return int(NakReason(value))
        except ValueError:
            raise ProtocolError(f"{where} must be a NakReason, got {value!r}") from None
    if kind == "faults":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ProtocolError(f"{where} must be Fault flags (an integer), got {value!r}")
        if not 0 <= int(value) <= 0xFFFF:
            raise ProtocolError(f"{where} = {value!r} does not fit 16 bits")
        return int(value)
    raise AssertionError(kind)  # pragma: no cover


_REFS = {"down": 0, "up": 1}
_KNOWN_TYPES = frozenset(int(t) for t in MsgType)
_REF_NAMES = {0: "down", 1: "up"}
#: The double pendulum's equilibria (first word the first link, second word the second) as
#: the reference byte of :class:`SetDoubleGains`: bit 0 set measures ``theta2`` from pi
#: (else 0), bit 1 set measures ``theta3`` (the second link relative to the first) from pi;
#: the same references as :func:`labkit.systems.double_rig.references` (a test checks it).
DOUBLE_REFERENCES: dict[str, int] = {"down-down": 0, "up-up": 1, "down-up": 2, "up-down": 3}
_DOUBLE_REF_NAMES = {v: k for k, v in DOUBLE_REFERENCES.items()}


def _from_wire(f: _Field, raw: Any) -> Any:
    kind = f.kind
    if kind == "int" or kind == "f32":
        return raw
    if kind == "fixed":
        return raw / f.scale
    if kind == "bool":
        if raw > 1:
            raise MalformedFrameError(f"field {f.name}: boolean byte {raw} is not 0 or 1")
        return bool(raw)
    if kind == "ref":
        if raw not in _REF_NAMES:
            raise MalformedFrameError(f"field {f.name}: reference byte {raw} is not 0 or 1")
        return _REF_NAMES[raw]
    if kind == "ref2":
        if raw not in _DOUBLE_REF_NAMES:
            raise MalformedFrameError(f"field {f.name}: reference byte {raw} is not 0 to 3")
        return _DOUBLE_REF_NAMES[raw]
    if kind == "enum_type":  # a type byte this module does not know stays an int
        return MsgType(raw) if raw in _KNOWN_TYPES else raw
    if kind == "enum_reason":
        try:
            return NakReason(raw)
        except ValueError:
            raise MalformedFrameError(f"field {f.name}: unknown NAK reason {raw}") from None
    if kind == "faults":
        return Fault(raw)
    raise AssertionError(kind)  # pragma: no cover


def _seq16() -> _Field:
    return _Field("seq", "H", "int")


# --------------------------------------------------------------------------------------
# Messages
# --------------------------------------------------------------------------------------


class Message:
    """Base class of all messages. ``TYPE`` is the type byte, ``FIELDS`` the payload layout."""

    TYPE: ClassVar[MsgType]
    FIELDS: ClassVar[tuple[_Field, ...]]
    #: Hello and HelloReply keep their layout in every protocol version (see PROTOCOL.md).
    FROZEN_LAYOUT: ClassVar[bool] = False
    __slots__ = ()


_REGISTRY: dict[int, type[Message]] = {}


def _message(type_code: MsgType, *layout: _Field, frozen_layout: bool = False):
    """Class decorator: make a frozen dataclass message with the given payload layout."""

    def wrap(cls):
        cls = dataclass(frozen=True, slots=True)(cls)
        names = [f.name for f in fields(cls) if f.name != "protocol_version"]
        assert names == [f.name for f in layout], (cls.__name__, names)
        cls.TYPE = type_code
        cls.FIELDS = tuple(layout)
        cls.FROZEN_LAYOUT = frozen_layout
        cls._STRUCT = struct.Struct("<BB" + "".join(f.code for f in layout))
        cls._PAYLOAD_SIZE = cls._STRUCT.size - 2
        _REGISTRY[int(type_code)] = cls
        return cls

    return wrap


@_message(MsgType.HELLO, _seq16(), frozen_layout=True)
class Hello(Message):
    """Host -> device: start a session (handshake). The device answers :class:`HelloReply`.

    Attributes
    ----------
    seq : int
        Command id (u16), echoed in the reply.
    protocol_version : int
        Protocol version of the sender, carried in the header byte (u8).
    """

    seq: int
    protocol_version: int = PROTOCOL_VERSION


@_message(
    MsgType.HELLO_REPLY,
    _seq16(),
    _Field("firmware_version", "H", "int"),
    _Field("device_id", "I", "int"),
    _Field("loop_rate", "H", "int", "Hz", lo=1),
    _Field("arm_counts_per_rev", "I", "int", "counts", lo=1),
    _Field("pendulum_counts_per_rev", "I", "int", "counts", lo=1),
    _Field("max_voltage", "H", "fixed", "V", scale=1000),
    _Field("velocity_cutoff", "f", "f32", "rad/s", lo=0.0),
    frozen_layout=True,
)
class HelloReply(Message):
    """Device -> host: answer to :class:`Hello`, describing the rig.

    Attributes
    ----------
    seq : int
        The ``seq`` of the :class:`Hello` answered (u16).
    firmware_version : int
        Firmware build number (u16, opaque to the protocol).
    device_id : int
        Identifier of this rig (u32, e.g. a serial number).
    loop_rate : int
        Control loop rate in Hz (u16); samples are taken at this rate.
    arm_counts_per_rev, pendulum_counts_per_rev : int
        Encoder counts per revolution of the arm and of the pendulum (u32, >= 1);
        angle in rad = ``2 pi counts / counts_per_rev``.
    max_voltage : float
        The rig's hardware voltage limit in V (u16 mV); the clamp may be raised up to it.
    velocity_cutoff : float
        Cut-off of the firmware's velocity filter in rad/s (f32; 0 = plain difference).
    protocol_version : int
        Protocol version of the device, carried in the header byte (u8).
    """

    seq: int
    firmware_version: int
    device_id: int
    loop_rate: int
    arm_counts_per_rev: int
    pendulum_counts_per_rev: int
    max_voltage: float
    velocity_cutoff: float
    protocol_version: int = PROTOCOL_VERSION


@_message(MsgType.PING, _seq16())
class Ping(Message):
    """Host -> device: keepalive; resets the watchdog and is acknowledged (:class:`Ack`).

    Attributes
    ----------
    seq : int
        Command id (u16).
    """

    seq: int


@_message(
    MsgType.SET_GAINS,
    _seq16(),
    _Field("kp1", "f", "f32", "V/rad"),
    _Field("kp2", "f", "f32", "V/rad"),
    _Field("kd1", "f", "f32", "V s/rad"),
    _Field("kd2", "f", "f32", "V s/rad"),
    _Field("theta2_reference", "B", "ref"),
)
class SetGains(Message):
    """Host -> device: gains of the rig PD law, handout eq. (17).

    ``u_pd = -(kp1 theta1 + kp2 phi + kd1 theta1_dot + kd2 theta2_dot)`` in V, where
    ``phi = wrap(theta2)`` (``theta2_reference="down"``) or ``phi = wrap(theta2 - pi)``
    (``"up"``), wrapped to (-pi, pi] (:func:`labkit.simulate.rig_pd_law`).

    Attributes
    ----------
    seq : int
        Command id (u16).
    kp1, kp2 : float
        Proportional gains in V/rad (f32).
    kd1, kd2 : float
        Derivative gains in V s/rad (f32).
    theta2_reference : str
        ``"down"`` or ``"up"`` (u8 0 or 1): equilibrium the pendulum angle is measured from.
    """

    seq: int
    kp1: float
    kp2: float
    kd1: float
    kd2: float
    theta2_reference: str = "down"


@_message(MsgType.SET_CONTROLLER, _seq16(), _Field("enabled", "B", "bool"))
class SetController(Message):
    """Host -> device: switch the PD law on or off.

    Attributes
    ----------
    seq : int
        Command id (u16).
    enabled : bool
        True: ``u = u_pd``; False: ``u = u_ff`` (u8 0 or 1). On is refused (NAK BAD_STATE)
        while ``u_ff != 0``: the output is never their sum.
    """

    seq: int
    enabled: bool


@_message(MsgType.SET_VOLTAGE, _seq16(), _Field("voltage", "h", "fixed", "V", scale=1000))
class SetVoltage(Message):
    """Host -> device: the open-loop voltage ``u_ff`` (the output while the controller is off;
    a nonzero value is refused with NAK BAD_STATE while the controller is on).

    Attributes
    ----------
    seq : int
        Command id (u16).
    voltage : float
        ``u_ff`` in V, sent as i16 millivolts (-32.768 V to 32.767 V); the device clamps
        the total output to the voltage clamp.
    """

    seq: int
    voltage: float


@_message(
    MsgType.SET_LIMITS,
    _seq16(),
    _Field("voltage_clamp", "H", "fixed", "V", scale=1000, lo=1),
    _Field("arm_angle_limit", "f", "f32", "rad", lo=0.0, lo_open=True),
    _Field("arm_speed_limit", "f", "f32", "rad/s", lo=0.0, lo_open=True),
    _Field("pendulum_speed_limit", "f", "f32", "rad/s", lo=0.0, lo_open=True),
    _Field("watchdog_timeout", "H", "fixed", "s", scale=1000, lo=1),
)
class SetLimits(Message):
    """Host -> device: safety limits (all of them at once).

    Attributes
    ----------
    seq : int
        Command id (u16).
    voltage_clamp : float
        Output clamp ``|u| <= voltage_clamp`` in V (u16 mV, > 0); the device refuses more
        than its ``max_voltage``.
    arm_angle_limit : float
        Arm angle trip ``|theta1| > limit`` in rad (f32, > 0).
    arm_speed_limit, pendulum_speed_limit : float
        Speed trips ``|theta_dot| > limit`` in rad/s (f32, > 0).
    watchdog_timeout : float
        Watchdog timeout in s (u16 ms, >= 1 ms; devices accept at least 0.01 s to 1 s).
    """

    seq: int
    voltage_clamp: float
    arm_angle_limit: float
    arm_speed_limit: float
    pendulum_speed_limit: float
    watchdog_timeout: float


@_message(MsgType.START_STREAM, _seq16(), _Field("decimation", "H", "int", lo=1))
class StartStream(Message):
    """Host -> device: start the sample stream (sample ``seq`` restarts at 0).

    Attributes
    ----------
    seq : int
        Command id (u16).
    decimation : int
        Send every ``decimation``-th loop sample (u16, >= 1; 1 = every loop).
    """

    seq: int
    decimation: int = 1


@_message(MsgType.STOP_STREAM, _seq16())
class StopStream(Message):
    """Host -> device: stop the sample stream.

    Attributes
    ----------
    seq : int
        Command id (u16).
    """

    seq: int


@_message(
    MsgType.ZERO_ENCODERS,
    _seq16(),
    _Field("arm", "B", "bool"),
    _Field("pendulum", "B", "bool"),
)
class ZeroEncoders(Message):
    """Host -> device: make the present encoder positions count 0 (refused, BAD_STATE, while
    the controller is on).

    Attributes
    ----------
    seq : int
        Command id (u16).
    arm, pendulum : bool
        Which encoders to zero (u8 0 or 1 each). The pendulum must hang at rest.
    """

    seq: int
    arm: bool = True
    pendulum: bool = True


@_message(MsgType.RESET_FAULT, _seq16())
class ResetFault(Message):
    """Host -> device: clear latched faults whose cause is gone.

    Acknowledged if no latched fault remains, else refused with ``FAULT_ACTIVE``.

    Attributes
    ----------
    seq : int
        Command id (u16).
    """

    seq: int


@_message(MsgType.ACK, _seq16(), _Field("command", "B", "enum_type"))
class Ack(Message):
    """Device -> host: a command was accepted and carried out.

    Attributes
    ----------
    seq : int
        The command's ``seq`` (u16).
    command : MsgType or int
        The command's type byte (u8).
    """

    seq: int
    command: MsgType


@_message(
    MsgType.NAK,
    _seq16(),
    _Field("command", "B", "enum_type"),
    _Field("reason", "B", "enum_reason"),
    _Field("detail", "I", "int"),
)
class Nak(Message):
    """Device -> host: a command was refused and had no effect.

    Attributes
    ----------
    seq : int
        The command's ``seq`` (u16; the first two payload bytes of the refused frame).
    command : MsgType or int
        The command's type byte (u8); a plain int for a type byte unknown to this module
        (a NAK ``UNKNOWN_TYPE`` echoes it).
    reason : NakReason
        Why (u8).
    detail : int
        Reason-specific detail (u32), see :class:`NakReason`.
    """

    seq: int
    command: MsgType
    reason: NakReason
    detail: int = 0


@_message(
    MsgType.SAMPLE,
    _Field("seq", "I", "int"),
    _Field("t_us", "I", "int", "us"),
    _Field("arm_counts", "i", "int", "counts"),
    _Field("pendulum_counts", "i", "int", "counts"),
    _Field("arm_velocity", "f", "f32", "rad/s"),
    _Field("pendulum_velocity", "f", "f32", "rad/s"),
    _Field("voltage", "h", "fixed", "V", scale=1000),
    _Field("faults", "H", "faults"),
)
class Sample(Message):
    """Device -> host: one control-loop sample of the stream.

    Attributes
    ----------
    seq : int
        Sample number since :class:`StartStream` (u32, +1 per sample sent): a jump is a loss.
    t_us : int
        Device time of the encoder read in microseconds (u32, wraps after 2**32 us).
    arm_counts, pendulum_counts : int
        Encoder positions in counts since the last zeroing (i32).
    arm_velocity, pendulum_velocity : float
        Filtered velocity estimates in rad/s (f32).
    voltage : float
        Voltage applied in this loop after clamping and fault handling, in V (i16 mV).
    faults : Fault
        Fault and status flags (u16), see :class:`Fault`.
    """

    seq: int
    t_us: int
    arm_counts: int
    pendulum_counts: int
    arm_velocity: float
    pendulum_velocity: float
    voltage: float
    faults: Fault = Fault(0)


# version 2: the double pendulum (PROTOCOL.md section 13)


@_message(
    MsgType.SET_DOUBLE_GAINS,
    _seq16(),
    _Field("kp1", "f", "f32", "V/rad"),
    _Field("kp2", "f", "f32", "V/rad"),
    _Field("kp3", "f", "f32", "V/rad"),
    _Field("kd1", "f", "f32", "V s/rad"),
    _Field("kd2", "f", "f32", "V s/rad"),
    _Field("kd3", "f", "f32", "V s/rad"),
    _Field("reference", "B", "ref2"),
)
class SetDoubleGains(Message):
    """Host -> device: gains of a two-link rig's six-state law (handout eq. (17) extended).

    ``u = -(kp1 theta1 + kp2 phi2 + kp3 phi3 + kd1 theta1_dot + kd2 theta2_dot + kd3
    theta3_dot)`` in V, with ``phi2, phi3`` the angles ``theta2`` and ``theta3`` (the second
    link relative to the first) from the equilibrium ``reference``, wrapped to (-pi, pi]
    (:func:`labkit.systems.double_rig.state_feedback_law`). A single-link device refuses it
    (NAK ``LINKS``).

    Attributes
    ----------
    seq : int
        Command id (u16).
    kp1, kp2, kp3 : float
        Gains on theta1, phi2, phi3 in V/rad (f32).
    kd1, kd2, kd3 : float
        Gains on the filtered rates in V s/rad (f32).
    reference : str
        The equilibrium, one of :data:`DOUBLE_REFERENCES` (u8 0-3).
    """

    seq: int
    kp1: float
    kp2: float
    kp3: float
    kd1: float
    kd2: float
    kd3: float
    reference: str = "up-up"


@_message(MsgType.GET_CAPABILITIES, _seq16())
class GetCapabilities(Message):
    """Host -> device: what is this rig? The device answers :class:`Capabilities`.

    Attributes
    ----------
    seq : int
        Command id (u16), echoed in the reply.
    """

    seq: int


@_message(
    MsgType.CAPABILITIES,
    _seq16(),
    _Field("links", "B", "int", lo=1, hi=2),
    _Field("link2_counts_per_rev", "I", "int", "counts"),
)
class Capabilities(Message):
    """Device -> host: answer to :class:`GetCapabilities` (HELLO_REPLY keeps its layout).

    Attributes
    ----------
    seq : int
        The ``seq`` of the :class:`GetCapabilities` answered (u16).
    links : int
        Links of the pendulum: 1 (the handout's rig: SET_GAINS, SAMPLE) or 2 (the double
        pendulum: SET_DOUBLE_GAINS, DOUBLE_SAMPLE) (u8).
    link2_counts_per_rev : int
        Counts per revolution of the second link's encoder (u32; 0 on a single-link rig).
    """

    seq: int
    links: int
    link2_counts_per_rev: int


@_message(
    MsgType.DOUBLE_SAMPLE,
    _Field("seq", "I", "int"),
    _Field("t_us", "I", "int", "us"),
    _Field("arm_counts", "i", "int", "counts"),
    _Field("pendulum_counts", "i", "int", "counts"),
    _Field("link2_counts", "i", "int", "counts"),
    _Field("arm_velocity", "f", "f32", "rad/s"),
    _Field("pendulum_velocity", "f", "f32", "rad/s"),
    _Field("link2_velocity", "f", "f32", "rad/s"),
    _Field("voltage", "h", "fixed", "V", scale=1000),
    _Field("faults", "H", "faults"),
)
class DoubleSample(Message):
    """Device -> host: one control-loop sample of a two-link rig (a :class:`Sample` with the
    second link's encoder and velocity; ``theta3`` is the second link relative to the first).

    Attributes
    ----------
    seq, t_us : int
        As in :class:`Sample`.
    arm_counts, pendulum_counts, link2_counts : int
        Encoder positions of the arm (theta1), the first link (theta2) and the second link
        (theta3) in counts since the last zeroing (i32).
    arm_velocity, pendulum_velocity, link2_velocity : float
        Filtered velocity estimates in rad/s (f32).
    voltage : float
        Voltage applied in this loop, V (i16 mV).
    faults : Fault
        Fault and status flags (u16).
    """

    seq: int
    t_us: int
    arm_counts: int
    pendulum_counts: int
    link2_counts: int
    arm_velocity: float
    pendulum_velocity: float
    link2_velocity: float
    voltage: float
    faults: Fault = Fault(0)


#: Message class of every type byte.
MESSAGE_TYPES: dict[MsgType, type[Message]] = {MsgType(k): v for k, v in _REGISTRY.items()}

#: Longest frame body (version, type, payload, CRC) of any message, in bytes.
MAX_BODY_LEN = max(cls._STRUCT.size for cls in _REGISTRY.values()) + 2
#: Longest valid wire frame without its 0x00 delimiter (COBS adds 1 byte), in bytes.
MAX_WIRE_LEN = MAX_BODY_LEN + 1

#: The request types whose reply is a message of its own (not ACK or NAK).
REPLY_TYPES: dict[MsgType, MsgType] = {MsgType.HELLO: MsgType.HELLO_REPLY,
                                       MsgType.GET_CAPABILITIES: MsgType.CAPABILITIES}


def _sample_dtypes(cls: type[Message]) -> tuple[np.dtype, np.dtype]:
    """The array dtype (voltage in V as float64) and the packed wire dtype of a sample type."""
    numpy_code = {"I": "<u4", "i": "<i4", "f": "<f4", "h": "<i2", "H": "<u2"}
    wire = np.dtype([(f.name + ("_mv" if f.kind == "fixed" else ""), numpy_code[f.code])
                     for f in cls.FIELDS])
    out = np.dtype([(f.name, "<f8" if f.kind == "fixed" else numpy_code[f.code])
                    for f in cls.FIELDS])
    assert wire.itemsize == cls._PAYLOAD_SIZE
    return out, wire


#: NumPy dtype of the sample array of :meth:`FrameDecoder.feed_arrays` (SI units as in
#: :class:`Sample`; ``voltage`` already in V).
SAMPLE_DTYPE, _SAMPLE_WIRE_DTYPE = _sample_dtypes(Sample)
#: The same for a two-link rig's :class:`DoubleSample` (``FrameDecoder(samples=DoubleSample)``).
DOUBLE_SAMPLE_DTYPE, _DOUBLE_SAMPLE_WIRE_DTYPE = _sample_dtypes(DoubleSample)
_SAMPLE_TYPES = {Sample: (SAMPLE_DTYPE, _SAMPLE_WIRE_DTYPE),
                 DoubleSample: (DOUBLE_SAMPLE_DTYPE, _DOUBLE_SAMPLE_WIRE_DTYPE)}


def version_mismatch(device_version: int, where: str) -> str | None:
    """The one-line error of a device whose protocol version is not this host's, or None.

    Parameters
    ----------
    device_version : int
        The ``version`` byte of the device's HELLO_REPLY.
    where : str
        The rig, e.g. ``"the rig on /dev/ttyACM0"``.

    Returns
    -------
    str or None
        Names both versions and what to update: the firmware when it is older than this
        host, labkit when the device is newer.
    """
    if device_version == PROTOCOL_VERSION:
        return None
    if device_version < PROTOCOL_VERSION:
        todo = (f"update the rig's firmware to protocol version {PROTOCOL_VERSION} "
                "(labkit/rig/PROTOCOL.md; the emulator: python -m labkit.rig.emulator of this "
                f"labkit), or use a labkit release that speaks version {device_version}")
    else:
        todo = (f"update labkit to a release that speaks protocol version {device_version} "
                "(pip install --upgrade labkit), or load firmware of protocol version "
                f"{PROTOCOL_VERSION} onto the rig")
    return (f"{where} speaks protocol version {device_version}; this labkit speaks version "
            f"{PROTOCOL_VERSION}: {todo}")


# --------------------------------------------------------------------------------------
# Encoding and decoding
# --------------------------------------------------------------------------------------


def encode_body(msg: Message) -> bytes:
    """The frame body of ``msg``: version, type, payload and CRC-16 (before COBS).

    Parameters
    ----------
    msg : Message
        Any message instance.

    Returns
    -------
    bytes
        ``version:u8 type:u8 payload crc:u16``, little-endian.

    Raises
    ------
    ProtocolError
        If a field value does not fit its wire encoding (the message names the field, the
        value and the allowed range).
    """
    cls = type(msg)
    if not isinstance(msg, Message) or cls not in _REGISTRY.values():
        raise ProtocolError(f"not a protocol message: {msg!r}")
    version = msg.protocol_version if cls.FROZEN_LAYOUT else PROTOCOL_VERSION
    if isinstance(version, bool) or not isinstance(version, int) or not 0 <= version <= 255:
        raise ProtocolError(f"{cls.__name__}.protocol_version must be 0 to 255, got {version!r}")
    name = cls.__name__
    raw = [_to_wire(name, f, getattr(msg, f.name)) for f in cls.FIELDS]
    body = cls._STRUCT.pack(version, int(cls.TYPE), *raw)
    return body + crc16(body).to_bytes(2, "little")


def encode(msg: Message) -> bytes:
    """The wire frame of ``msg``: ``COBS(body)`` followed by the 0x00 delimiter.

    Parameters
    ----------
    msg : Message
        Any message instance.

    Returns
    -------
    bytes
        Bytes to write to the serial port.

    Raises
    ------
    ProtocolError
        If a field value does not fit its wire encoding.
    """
    return cobs_encode(encode_body(msg)) + b"\x00"


def decode_body(body: bytes) -> Message:
    """Parse a frame body (COBS already removed): check the CRC, version, type and size.

    Parameters
    ----------
    body : bytes
        ``version:u8 type:u8 payload crc:u16``.

    Returns
    -------
    Message
        The decoded message (fields in SI units as documented on each class).

    Raises
    ------
    CrcError
        If the CRC does not match (checked first, so garbage mostly lands here).
    VersionError
        If the version is not :data:`PROTOCOL_VERSION` (Hello and HelloReply excepted).
    MalformedFrameError
        If the body is too short, the type unknown, the payload size wrong for the type,
        or a boolean or enumerated field holds an undefined value.
    """
    n = len(body)
    if n < 4:
        raise MalformedFrameError(f"frame body of {n} bytes is shorter than 4 (header + CRC)")
    if crc16(body[:-2]) != body[-2] | (body[-1] << 8):
        raise CrcError(
            f"CRC mismatch: frame says {body[-2] | (body[-1] << 8):#06x}, "
            f"contents give {crc16(body[:-2]):#06x}"
        )
    version, type_code = body[0], body[1]
    cls = _REGISTRY.get(type_code)
    if cls is None:
        raise MalformedFrameError(f"unknown message type {type_code:#04x}")
    if version != PROTOCOL_VERSION and not cls.FROZEN_LAYOUT:
        raise VersionError(
            f"{cls.__name__} frame of protocol version {version}; this host speaks "
            f"version {PROTOCOL_VERSION}"
        )
    if n - 2 != cls._STRUCT.size:
        raise MalformedFrameError(
            f"{cls.__name__} payload is {n - 4} bytes, expected {cls._PAYLOAD_SIZE}"
        )
    values = cls._STRUCT.unpack_from(body)
    if cls is Sample:  # hot path: 1 kHz
        v = values
        return Sample(v[2], v[3], v[4], v[5], v[6], v[7], v[8] / 1000, Fault(v[9]))
    if cls is DoubleSample:
        v = values
        return DoubleSample(v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10] / 1000,
                            Fault(v[11]))
    kwargs = {f.name: _from_wire(f, raw) for f, raw in zip(cls.FIELDS, values[2:], strict=True)}
    if cls.FROZEN_LAYOUT:
        kwargs["protocol_version"] = version
    return cls(**kwargs)


def decode(frame: bytes) -> Message:
    """Parse one wire frame (COBS-encoded body, with or without the trailing 0x00).

    Parameters
    ----------
    frame : bytes
        One frame as produced by :func:`encode`.

    Returns
    -------
    Message
        The decoded message.

    Raises
    ------
    FrameError
        :class:`CrcError`, :class:`VersionError` or :class:`MalformedFrameError` (which also
        covers invalid COBS and a 0x00 byte inside the frame).
    """
    frame = bytes(frame)
    if frame.endswith(b"\x00"):
        frame = frame[:-1]
    return decode_body(cobs_decode(frame))


class FrameDecoder:
    """Streaming decoder: feed bytes as they arrive, get complete messages back.

    Frames end at 0x00. Any piece of bytes between two delimiters that is not a valid frame
    is dropped and counted (never raised); the next 0x00 resynchronizes. Empty pieces
    (repeated 0x00) are ignored silently, so a sender may emit a 0x00 before a frame to
    flush a partial frame at the receiver. The buffer of a partial frame never exceeds
    ``max_frame`` bytes: a longer piece is dropped and counted as oversized, and its rest
    is discarded up to the next 0x00.

    Parameters
    ----------
    max_frame : int, optional
        Longest accepted frame (COBS bytes, without delimiter); default
        :data:`MAX_WIRE_LEN`, the longest valid frame.
    samples : {Sample, DoubleSample}, optional
        The sample type :meth:`feed_arrays` batches (a single-link rig's :class:`Sample`,
        default, or a two-link rig's :class:`DoubleSample`); the attribute ``samples`` may
        be changed later (a host learns the links from CAPABILITIES).

    Attributes
    ----------
    frames : int
        Valid frames decoded.
    bad_crc : int
        Frames dropped for a CRC mismatch.
    malformed : int
        Frames dropped for invalid COBS, a wrong size, an unknown type or a bad field.
    bad_version : int
        Frames dropped for a protocol version other than :data:`PROTOCOL_VERSION`.
    oversized : int
        Pieces longer than ``max_frame`` dropped.
    """

    def __init__(self, max_frame: int = MAX_WIRE_LEN, *,
                 samples: type[Message] | None = None) -> None:
        if isinstance(max_frame, bool) or not isinstance(max_frame, int) or max_frame < 1:
            raise ValueError(f"FrameDecoder: max_frame must be an integer >= 1, got {max_frame!r}")
        self.max_frame = max_frame
        self.samples = Sample if samples is None else samples
        self.frames = 0
        self.bad_crc = 0
        self.malformed = 0
        self.bad_version = 0
        self.oversized = 0
        self._buf = b""
        self._discarding = False

    @property
    def errors(self) -> int:
        """Total frames dropped (bad CRC + malformed + bad version + oversized)."""
        return self.bad_crc + self.malformed + self.bad_version + self.oversized

    def stats(self) -> dict[str, int]:
        """The counters as a dict (``frames``, ``bad_crc``, ``malformed``, ``bad_version``,
        ``oversized``, ``buffered`` bytes of a partial frame)."""
        return {
            "frames": self.frames,
            "bad_crc": self.bad_crc,
            "malformed": self.malformed,
            "bad_version": self.bad_version,
            "oversized": self.oversized,
            "buffered": len(self._buf),
        }

    def reset(self) -> None:
        """Drop any partial frame (e.g. after reopening the port); counters are kept."""
        self._buf = b""
        self._discarding = False

    def _pieces(self, data: bytes) -> list[bytes]:
        """Split off the complete pieces, keep the partial tail (bounded)."""
        parts = bytes(data).split(b"\x00")
        tail = parts.pop()
        if parts:
            if self._discarding:  # rest of an oversized frame, already counted
                parts[0] = b""
                self._discarding = False
            elif self._buf:
                parts[0] = self._buf + parts[0]
            self._buf = tail
        elif not self._discarding:
            self._buf += tail
        if len(self._buf) > self.max_frame:
            self.oversized += 1
            self._buf = b""
            self._discarding = True
        return parts

    def _decode_piece(self, piece: bytes) -> Message | None:
        if len(piece) > self.max_frame:
            self.oversized += 1
            return None
        try:
            msg = decode_body(cobs_decode(piece))
        except CrcError:
            self.bad_crc += 1
            return None
        except VersionError:
            self.bad_version += 1
            return None
        except MalformedFrameError:
            self.malformed += 1
            return None
        self.frames += 1
        return msg

    def feed(self, data: bytes) -> list[Message]:
        """Add received bytes; return the messages completed by them, in order.

        Parameters
        ----------
        data : bytes
            Any bytes (any chunking of the stream gives the same messages and counters).

        Returns
        -------
        list of Message
            Decoded messages; invalid frames are counted in the attributes, never raised.
        """
        out = []
        for piece in self._pieces(data):
            if piece:
                msg = self._decode_piece(piece)
                if msg is not None:
                    out.append(msg)
        return out

    @property
    def samples(self) -> type[Message]:
        """The sample type :meth:`feed_arrays` batches (:class:`Sample` or
        :class:`DoubleSample`)."""
        return self._samples

    @samples.setter
    def samples(self, cls: type[Message]) -> None:
        if cls not in _SAMPLE_TYPES:
            raise ValueError(f"FrameDecoder: samples must be Sample or DoubleSample, got "
                             f"{cls!r}")
        self._samples = cls
        self._sample_head = bytes([PROTOCOL_VERSION, cls.TYPE])
        self._sample_body_len = cls._STRUCT.size + 2

    def feed_arrays(self, data: bytes) -> tuple[np.ndarray, list[Message]]:
        """Like :meth:`feed`, with the sample frames returned as one array (batched path).

        Sample frames (of the type :attr:`samples`) are recognised by their fixed encoded
        length, COBS-decoded and CRC-checked row by row in C-speed primitives and converted
        with one :func:`numpy.frombuffer`; every other frame goes through :meth:`feed`'s
        path. Counters are updated exactly as by :meth:`feed`.

        Parameters
        ----------
        data : bytes
            Any bytes.

        Returns
        -------
        samples : numpy.ndarray
            Structured array of dtype :data:`SAMPLE_DTYPE` (or :data:`DOUBLE_SAMPLE_DTYPE`
            for ``samples=DoubleSample``), in arrival order.
        others : list of Message
            All other messages, in arrival order (their order relative to the samples is
            not kept; use ``Sample.seq``/``t_us`` to line them up).
        """
        bodies = []
        others = []
        cls = self._samples
        body_len = self._sample_body_len
        enc_len = body_len + 1
        head = self._sample_head
        for piece in self._pieces(data):
            if not piece:
                continue
            if len(piece) == enc_len:
                try:
                    body = cobs_decode(piece)
                except MalformedFrameError:
                    self.malformed += 1
                    continue
                if len(body) == body_len and body[:2] == head:
                    if crc16(body[:-2]) != body[-2] | (body[-1] << 8):
                        self.bad_crc += 1
                        continue
                    self.frames += 1
                    bodies.append(body[2:-2])
                    continue
            msg = self._decode_piece(piece)
            if msg is None:
                continue
            if type(msg) is cls:  # cannot happen (samples have one length); kept safe
                bodies.append(encode_body(msg)[2:-2])
            else:
                others.append(msg)
        return _bodies_to_array(bodies, cls), others


def _bodies_to_array(payloads: list[bytes], cls: type[Message] = Sample) -> np.ndarray:
    out_dtype, wire_dtype = _SAMPLE_TYPES[cls]
    wire = np.frombuffer(b"".join(payloads), dtype=wire_dtype)
    out = np.empty(len(wire), dtype=out_dtype)
    for name in out_dtype.names:
        if name != "voltage":
            out[name] = wire[name]
    out["voltage"] = wire["voltage_mv"] / 1000.0
    return out


def samples_to_array(samples: list[Sample]) -> np.ndarray:
    """Stack sample messages into one structured array of :data:`SAMPLE_DTYPE` (or of
    :data:`DOUBLE_SAMPLE_DTYPE` for :class:`DoubleSample` messages).

    Parameters
    ----------
    samples : list of Sample or list of DoubleSample
        Decoded samples of one type (e.g. from :meth:`FrameDecoder.feed`).

    Returns
    -------
    numpy.ndarray
        One row per sample, fields as in the message class (``voltage`` in V).
    """
    kinds = {type(s) for s in samples}
    if len(kinds) > 1 or not kinds <= set(_SAMPLE_TYPES):
        raise ValueError("samples_to_array: a list of Sample or of DoubleSample messages (one "
                         f"type), got {sorted(k.__name__ for k in kinds)}")
    dtype = _SAMPLE_TYPES[kinds.pop() if kinds else Sample][0]
    out = np.empty(len(samples), dtype=dtype)
    for name in dtype.names:
        out[name] = [getattr(s, name) for s in samples]
    return out


# --------------------------------------------------------------------------------------
# Human-readable frame dumps (used for PROTOCOL.md's worked examples and for debugging)
# --------------------------------------------------------------------------------------


def _value_text(f: _Field, value: Any) -> str:
    if f.kind == "enum_type":
        return f"MsgType.{MsgType(value).name}" if value in _KNOWN_TYPES else f"{value:#04x}"
    if f.kind == "enum_reason":
        return f"NakReason.{NakReason(value).name}"
    if f.kind == "faults":
        flag = Fault(value)
        if int(flag) and flag.name is not None and "|" not in flag.name:
            return f"Fault.{flag.name}"
        return f"{int(flag):#06x}"
    if f.kind == "f32":
        return repr(float(np.float32(value)))
    if f.kind == "int":
        return repr(int(value))
    return repr(value)


def _raw_text(f: _Field, raw: Any) -> str:
    if f.kind == "fixed":
        wire_unit = {"V": "mV", "s": "ms"}[f.unit]
        return f"{raw} {wire_unit} = {raw / f.scale:g} {f.unit}"
    if f.kind == "f32":
        return f"{raw!r} {f.unit} (float32)".replace("  ", " ")
    if f.kind == "enum_type":
        return f"{raw:#04x} {MsgType(raw).name if raw in _KNOWN_TYPES else '(unknown type)'}"
    if f.kind == "enum_reason":
        return f"{raw} {NakReason(raw).name}"
    if f.kind == "faults":
        names = [m.name for m in Fault if raw & m]
        return f"{raw:#06x}" + (f" {'|'.join(names)}" if names else "")
    if f.kind == "ref":
        return f"{raw} ({_REF_NAMES.get(raw, '?')})"
    if f.kind == "ref2":
        return f"{raw} ({_DOUBLE_REF_NAMES.get(raw, '?')})"
    if f.kind == "bool":
        return f"{raw} ({bool(raw)})"
    return f"{raw} {f.unit}".rstrip()


def describe_frame(msg: Message) -> str:
    """Annotated hex dump of the frame of ``msg``: each field's bytes, the CRC, the wire bytes.

    The worked examples in PROTOCOL.md are this function's output (a test regenerates them),
    and it is handy when debugging firmware against a capture.

    Parameters
    ----------
    msg : Message
        Any message that :func:`encode` accepts.

    Returns
    -------
    str
        Several lines: the message as a constructor call, one line per body field
        (hex bytes, name, wire value, SI value), and the wire bytes.
    """
    cls = type(msg)
    body = encode_body(msg)
    args = ", ".join(f"{f.name}={_value_text(f, getattr(msg, f.name))}" for f in cls.FIELDS)
    if cls.FROZEN_LAYOUT and msg.protocol_version != PROTOCOL_VERSION:
        args += f", protocol_version={msg.protocol_version}"
    lines = [f"{cls.__name__}({args})"]
    raw = cls._STRUCT.unpack_from(body)

    def row(chunk: bytes, text: str) -> None:
        lines.append(f"  {chunk.hex(' '):<12s} {text}")

    row(body[0:1], f"version = {body[0]}")
    row(body[1:2], f"type = {body[1]:#04x} {cls.TYPE.name}")
    offset = 2
    for f, value in zip(cls.FIELDS, raw[2:], strict=True):
        size = struct.calcsize("<" + f.code)
        row(body[offset : offset + size], f"{f.name} = {_raw_text(f, value)}")
        offset += size
    crc = int.from_bytes(body[-2:], "little")
    row(body[-2:], f"crc = {crc:#06x} (CRC-16/CCITT-FALSE of the {len(body) - 2} bytes above)")
    lines.append(f"  wire (COBS + 0x00): {encode(msg).hex(' ')}")
    return "\n".join(lines)
