"""The message schema of imud's PUB socket: encode and decode (docs/protocol.md).

One module used by both ends, so the publisher and every Python client
agree byte for byte. Knows nothing of sockets.

A message is three ZeroMQ frames ``[topic, header, payload]``:

- topic: UTF-8 ``imud/<device>/<kind>`` (heartbeat ``imud/_/heartbeat``);
- header: :data:`HEADER` (64 bytes, little-endian, fixed layout);
- payload: ``n_rows * n_cols`` float64 little-endian, row-major, columns
  :data:`COLUMNS` [kind] (rows kinds), or one UTF-8 JSON object (JSON kinds).

The layout is versioned by :data:`PROTOCOL_VERSION`; any change to a field,
a kind code or a column list bumps it.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field

import numpy as np

from imud.plain import plain
from imud.schema import IN_COLS

PROTOCOL_VERSION = 2   # 2: utc_offset_ns, FLAG_T_HOST, FLAG_SIMULATED, raw columns named ("Versions")
MAGIC = b"IMUD"

# magic, version, kind, flags, topic_seq, first_seq, n_rows, n_cols,
# host_ns_first, host_ns_last, pub_ns, utc_offset_ns
HEADER = struct.Struct("<4sHBBQqIIqqqq")
assert HEADER.size == 64

# Kind codes (header byte 6) and topic suffixes.
RAW, ORIENTATION, MOTION, SEGMENT, STATUS, HEARTBEAT = 1, 2, 3, 4, 5, 6
KIND_NAMES = {RAW: "raw", ORIENTATION: "orientation", MOTION: "motion",
              SEGMENT: "segment", STATUS: "status", HEARTBEAT: "heartbeat"}
KIND_CODES = {v: k for k, v in KIND_NAMES.items()}
ROW_KINDS = (RAW, ORIENTATION, MOTION)
JSON_KINDS = (SEGMENT, STATUS, HEARTBEAT)

# Bits of the header's flags byte.
FLAG_JSON = 1         # payload is a UTF-8 JSON object (else float64 rows)
FLAG_LAST_VALUE = 2   # re-sent last value for a new subscriber (seen before if topic_seq not new)
FLAG_T_HOST = 4       # the rows' t is on the daemon host's CLOCK_MONOTONIC: UTC = t + utc_offset
FLAG_SIMULATED = 8    # the device is simulated (fake, playback): no sensor measured this

# Columns of the row kinds. ``seq`` is the device's sequence number of the
# sample (exact in float64 below 2**53). Raw rows may carry more columns
# after these: the device's extra columns (DeviceInfo.extra_cols).
COLUMNS = {
    RAW: ["seq"] + IN_COLS,
    ORIENTATION: ["seq", "t", "qw", "qx", "qy", "qz", "roll", "pitch", "yaw",
                  "fqw", "fqx", "fqy", "fqz"],
    MOTION: ["seq", "t", "state", "arel_x", "arel_y", "arel_z", "vel_x", "vel_y", "vel_z",
             "dist_x", "dist_y", "dist_z", "path", "pos_e", "pos_n", "pos_u", "flags"],
}

HEARTBEAT_DEVICE = "_"


class WireError(ValueError):
    """A message that is not valid imud protocol (the text says which part)."""


def topic(device: str, kind: int) -> bytes:
    return f"imud/{device}/{KIND_NAMES[kind]}".encode()


def encode_header(kind: int, flags: int, topic_seq: int, first_seq: int, n_rows: int,
                  n_cols: int, host_ns_first: int, host_ns_last: int, pub_ns: int,
                  utc_offset_ns: int = 0) -> bytes:
    return HEADER.pack(MAGIC, PROTOCOL_VERSION, kind, flags, topic_seq, first_seq,
                       n_rows, n_cols, host_ns_first, host_ns_last, pub_ns, utc_offset_ns)


def encode_rows(rows: np.ndarray) -> bytes:
    """Payload of a rows kind: float64 little-endian, row-major."""
    return np.ascontiguousarray(rows, dtype="<f8").tobytes()


def encode_json(obj: dict) -> bytes:
    """Payload of a JSON kind: compact UTF-8 JSON; NaN/Inf become null."""
    return json.dumps(plain(obj, finite=True), separators=(",", ":"), allow_nan=False).encode()


@dataclass
class Message:
    """One decoded PUB message."""

    topic: str
    device: str
    kind: str
    flags: int
    topic_seq: int
    first_seq: int
    host_ns_first: int
    host_ns_last: int
    pub_ns: int
    rows: np.ndarray | None = None      # (n_rows, n_cols) for rows kinds
    columns: list = field(default_factory=list)
    data: dict | None = None            # JSON kinds
    recv_ns: int = 0                    # receiver's CLOCK_MONOTONIC at receive (set by the client)
    utc_offset_ns: int = 0              # daemon's Unix time minus its CLOCK_MONOTONIC, ns

    @property
    def last_value(self) -> bool:
        return bool(self.flags & FLAG_LAST_VALUE)

    @property
    def simulated(self) -> bool:
        return bool(self.flags & FLAG_SIMULATED)

    def column(self, name: str) -> np.ndarray:
        return self.rows[:, self.columns.index(name)]

    @property
    def utc(self) -> np.ndarray | None:
        """UTC of each row as Unix seconds (float64: 0.25 us steps), or None when the rows'
        ``t`` is not on the daemon's clock (a playback, a fast fake) or there is no mapping.
        Uncertainty: docs/protocol.md, "Time"."""
        if self.rows is None or not self.flags & FLAG_T_HOST or not self.utc_offset_ns:
            return None
        return self.rows[:, self.columns.index("t")] + self.utc_offset_ns * 1e-9

    def to_dict(self) -> dict:
        """A JSON-able dict: ``topic`` first; rows as lists of per-column lists, then
        ``utc`` per row when known."""
        d = {"topic": self.topic, "device": self.device, "kind": self.kind,
             "topic_seq": self.topic_seq, "host_ns_first": self.host_ns_first,
             "host_ns_last": self.host_ns_last, "pub_ns": self.pub_ns,
             "utc_offset_ns": self.utc_offset_ns}
        if self.last_value:
            d["last_value"] = True
        if self.simulated and self.rows is not None:   # a JSON payload says it itself
            d["simulated"] = True
        if self.rows is not None:
            d["n_rows"] = int(self.rows.shape[0])
            for i, name in enumerate(self.columns):
                d[name] = plain(self.rows[:, i], finite=True)
            utc = self.utc
            if utc is not None:
                d["utc"] = plain(utc, finite=True)
        else:
            d.update(self.data or {})
        return d


def decode(frames: list[bytes]) -> Message:
    """Decode ``[topic, header, payload]``; raise WireError naming what is wrong.

    A raw message's extra columns are ``extraN`` here: their names are in the
    device's status (``raw_columns``; imud.client.Subscriber puts them in)."""
    if len(frames) != 3:
        raise WireError(f"expected 3 frames, got {len(frames)}")
    topic_b, header, payload = (bytes(f) for f in frames)
    if len(header) != HEADER.size:
        raise WireError(f"header is {len(header)} bytes, expected {HEADER.size}")
    (magic, version, kind, flags, topic_seq, first_seq, n_rows, n_cols,
     ns_first, ns_last, pub_ns, utc_offset) = HEADER.unpack(header)
    if magic != MAGIC:
        raise WireError(f"bad magic {magic!r}")
    if version != PROTOCOL_VERSION:
        raise WireError(f"protocol version {version}, this client speaks {PROTOCOL_VERSION}")
    if kind not in KIND_NAMES:
        raise WireError(f"unknown kind code {kind}")
    try:
        name = topic_b.decode()
        _, device, _ = name.split("/", 2)
    except (UnicodeDecodeError, ValueError):
        raise WireError(f"bad topic {topic_b!r}") from None
    msg = Message(name, device, KIND_NAMES[kind], flags, topic_seq, first_seq,
                  ns_first, ns_last, pub_ns, utc_offset_ns=utc_offset)
    if flags & FLAG_JSON:
        try:
            msg.data = json.loads(payload.decode())
        except (UnicodeDecodeError, ValueError) as exc:
            raise WireError(f"bad JSON payload: {exc}") from None
        return msg
    if len(payload) != 8 * n_rows * n_cols:
        raise WireError(f"payload is {len(payload)} bytes, header says {n_rows}x{n_cols} float64")
    msg.rows = np.frombuffer(payload, dtype="<f8").reshape(n_rows, n_cols)
    cols = list(COLUMNS[kind])
    if n_cols > len(cols):
        cols += [f"extra{i}" for i in range(n_cols - len(cols))]
    msg.columns = cols[:n_cols]
    return msg
