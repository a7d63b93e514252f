"""The rig datagram protocol, version 1: a fixed, little-endian UDP layout (README.md).

Every datagram is a 40-byte header followed by a payload of float64 values whose count
is fixed by the datagram's kind:

    offset size type     field
    0      4    4 bytes  magic, b"FRIG"
    4      2    uint16   version (1)
    6      1    uint8    kind (CONFIG .. STOP_ACK below)
    7      1    uint8    flags (FLAG_* below)
    8      4    uint32   sequence: the sender's datagram number (a retransmitted STEP
                         keeps its number; every datagram the rig sends gets a new one)
    12     4    uint32   ack: host -> rig, the newest rig sequence the host accepted;
                         rig -> host, the command sequence the rig last applied
    16     8    float64  send_time: the sender's monotonic clock when sent [s]
    24     8    float64  echo_time: the send_time of the peer datagram acknowledged [s]
                         (the host's round trip is its clock now minus echo_time, minus
                         the rig's dwell; no clock synchronisation needed)
    32     8    float64  sim_time: host -> rig, t_k the command applies from; rig -> host,
                         the rig's simulated time of the state [s]
    40     ...  float64  payload (CYCLIC_PAYLOAD or CONFIG_PAYLOAD values)

A datagram with another magic, another version, an unknown kind or a size other than
that of its kind is rejected (and counted) by the receiver. Pure Python, no FMI: bundled
in the RigInterface FMU and imported by the rig emulator.
"""
from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import NamedTuple

from fascdf_common.manipulator import D2_SHAPES

MAGIC = b"FRIG"
VERSION = 1

# kinds
CONFIG = 1      # host -> rig: plant parameters and mode; the rig resets and arms
CONFIG_ACK = 2  # rig -> host: configuration accepted (or REJECTED); payload = initial state
STEP = 3        # host -> rig (lockstep): advance exactly h from sim_time with u held
COMMAND = 4     # host -> rig (free-running): the newest torque
STATE = 5       # rig -> host: measured state
STOP = 6        # host -> rig: zero the torque and stop
STOP_ACK = 7    # rig -> host: stopped; payload = final state
KIND_NAMES = {CONFIG: "CONFIG", CONFIG_ACK: "CONFIG_ACK", STEP: "STEP", COMMAND: "COMMAND",
              STATE: "STATE", STOP: "STOP", STOP_ACK: "STOP_ACK"}

# flags
FLAG_FREE = 0x01        # CONFIG: free-running mode requested; rig -> host: the rig runs free
FLAG_WATCHDOG = 0x02    # rig: the watchdog tripped (commands stopped arriving), torque is zero
FLAG_STOPPED = 0x04     # rig: stopped or not started, torque is zero
FLAG_REJECTED = 0x08    # rig: this request was refused (not configured, mode mismatch, bad config)
FLAG_RETRANSMIT = 0x10  # host: this CONFIG/STEP/COMMAND/STOP repeats an earlier one (same sequence)

HEADER = struct.Struct("<4sHBBIIddd")
CYCLIC_PAYLOAD = 6
CONFIG_PAYLOAD = 40
CYCLIC = struct.Struct(HEADER.format + f"{CYCLIC_PAYLOAD}d")
CONFIG_LAYOUT = struct.Struct(HEADER.format + f"{CONFIG_PAYLOAD}d")
SIZE_OF_KIND = {kind: (CONFIG_LAYOUT.size if kind == CONFIG else CYCLIC.size) for kind in KIND_NAMES}
MAX_SIZE = CONFIG_LAYOUT.size

# payload positions
# STEP:    [u, h, 0, 0, 0, 0]      COMMAND: [u, 0, 0, 0, 0, 0]      STOP: zeros
# STATE, CONFIG_ACK, STOP_ACK: [y, y_dot, d1, d2, u_applied, dwell]
#   dwell: rig seconds between receiving the command it echoes and sending this datagram
#   (CONFIG_ACK: dwell = the rig's internal tick instead)
P_U, P_H = 0, 1
P_Y, P_Y_DOT, P_D1, P_D2, P_U_APPLIED, P_DWELL = range(6)
P_TICK = P_DWELL

#: CONFIG payload, in order (W row-major 4 x 4; entries beyond q are ignored); padded with zeros.
Q_MAX = 4
CONFIG_FIELDS: tuple[str, ...] = (
    "a", "sigma", "M", "g", "l", "y0", "y_dot0", "q",
    *[f"W[{i},{j}]" for i in range(1, Q_MAX + 1) for j in range(1, Q_MAX + 1)],
    *[f"S[{j}]" for j in range(1, Q_MAX + 1)],
    *[f"mu0[{j}]" for j in range(1, Q_MAX + 1)],
    "d2_shape", "d2_amplitude", "d2_frequency", "start_time",
)
#: d2_shape travels as its index in D2_SHAPES (fascdf_common.manipulator).
MODES = ("lockstep", "free")

assert len(CONFIG_FIELDS) <= CONFIG_PAYLOAD
assert HEADER.size == 40 and CYCLIC.size == 88 and CONFIG_LAYOUT.size == 360


class Datagram(NamedTuple):
    kind: int
    flags: int
    sequence: int
    ack: int
    send_time: float
    echo_time: float
    sim_time: float
    payload: tuple[float, ...]


def encode(kind: int, flags: int, sequence: int, ack: int, send_time: float, echo_time: float,
           sim_time: float, payload: Sequence[float] = ()) -> bytes:
    """One datagram; the payload is padded with zeros to its kind's fixed length."""
    layout, length = (CONFIG_LAYOUT, CONFIG_PAYLOAD) if kind == CONFIG else (CYCLIC, CYCLIC_PAYLOAD)
    if kind not in KIND_NAMES:
        raise ValueError(f"unknown datagram kind {kind}")
    if len(payload) > length:
        raise ValueError(f"{KIND_NAMES[kind]} payload holds {length} values, got {len(payload)}")
    values = list(payload) + [0.0] * (length - len(payload))
    return layout.pack(MAGIC, VERSION, kind, flags, sequence & 0xFFFFFFFF, ack & 0xFFFFFFFF,
                       send_time, echo_time, sim_time, *values)


def decode(data: bytes) -> tuple[Datagram | None, str]:
    """(datagram, "") or (None, reason) for a datagram to reject."""
    if len(data) < HEADER.size:
        return None, f"size {len(data)} < header {HEADER.size}"
    if data[:4] != MAGIC:
        return None, f"magic {data[:4]!r}"
    version, kind = struct.unpack_from("<HB", data, 4)
    if version != VERSION:
        return None, f"version {version}"
    expected = SIZE_OF_KIND.get(kind)
    if expected is None:
        return None, f"kind {kind}"
    if len(data) != expected:
        return None, f"size {len(data)} != {expected} for {KIND_NAMES[kind]}"
    fields = (CONFIG_LAYOUT if kind == CONFIG else CYCLIC).unpack(data)
    return Datagram(kind, fields[3], fields[4], fields[5], fields[6], fields[7], fields[8],
                    tuple(fields[9:])), ""


class RejectCounter:
    """Counts rejected datagrams; keeps the first reasons for messages."""

    def __init__(self) -> None:
        self.count = 0
        self.reasons: list[str] = []

    def __call__(self, reason: str) -> None:
        self.count += 1
        if len(self.reasons) < 5:
            self.reasons.append(reason)


def config_payload(values: dict[str, float | int | str]) -> list[float]:
    """CONFIG payload from parameter values (d2_shape as its name)."""
    out = []
    for name in CONFIG_FIELDS:
        value = values[name]
        if name == "d2_shape":
            out.append(float(D2_SHAPES.index(str(value))))
        else:
            out.append(float(value))
    return out


def config_values(payload: Sequence[float]) -> dict[str, float | int | str]:
    """Inverse of config_payload; raises ValueError for a malformed q or d2_shape."""
    values: dict[str, float | int | str] = dict(zip(CONFIG_FIELDS, payload))
    q = values["q"]
    if not (math.isfinite(q) and float(q).is_integer() and 1 <= q <= Q_MAX):
        raise ValueError(f"q must be an integer from 1 to {Q_MAX}, got {q}")
    values["q"] = int(q)
    shape = values["d2_shape"]
    if not (math.isfinite(shape) and float(shape).is_integer() and 0 <= shape < len(D2_SHAPES)):
        raise ValueError(f"d2_shape code must be 0..{len(D2_SHAPES) - 1}, got {shape}")
    values["d2_shape"] = D2_SHAPES[int(shape)]
    return values


class SequenceTracker:
    """Classifies incoming sequence numbers: new, duplicate or older (arrived after a newer one).

    lost = numbers between the first and the highest seen that never arrived (a reordered
    datagram that arrives later is not lost). Remembers the last WINDOW numbers.
    """

    NEW, DUPLICATE, OLDER = "new", "duplicate", "older"
    WINDOW = 4096

    def __init__(self) -> None:
        self.first: int | None = None
        self.highest = -1
        self.unique = 0
        self._seen: set[int] = set()

    def observe(self, sequence: int) -> str:
        if self.first is None:
            self.first = self.highest = sequence
            self.unique = 1
            self._seen.add(sequence)
            return self.NEW
        if sequence > self.highest:
            self.highest = sequence
            self.unique += 1
            self._seen.add(sequence)
            if len(self._seen) > 2 * self.WINDOW:
                floor = self.highest - self.WINDOW
                self._seen = {s for s in self._seen if s > floor}
            return self.NEW
        if sequence in self._seen:
            return self.DUPLICATE
        if sequence >= self.first and sequence > self.highest - self.WINDOW:
            self._seen.add(sequence)
            self.unique += 1
        return self.OLDER

    @property
    def lost(self) -> int:
        if self.first is None:
            return 0
        return max(0, self.highest - self.first + 1 - self.unique)
