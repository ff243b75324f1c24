"""The PUB side of the daemon: an XPUB socket that never blocks the core.

Used from the consumer thread only (ZeroMQ sockets belong to one thread).
The rows of raw, orientation and motion are sent from the same thread by
its jitted loop (imud.consumer, ``native``), straight through libzmq;
they count here and their last values are answered from here too.

- Every send is non-blocking. Past a subscriber's high-water mark ZeroMQ
  drops messages to that subscriber alone; the others and the core go on.
  Subscribers see such losses as gaps in the header's per-topic
  ``topic_seq``; ``errors`` counts sends that failed outright.
- Last value: the socket is an XPUB with XPUB_VERBOSE, so every
  subscription reaches us, also a second one for the same prefix. On each,
  the last message of every topic matching the prefix is sent again with
  FLAG_LAST_VALUE set and its original ``topic_seq`` (other subscribers of
  that topic may see it twice and drop it by the seq; imud.client does).

Any peer may connect to the data socket (without CURVE), so what a peer
sends is bounded (docs/protocol.md, "Limits"). On a tcp:// endpoint without
CURVE the network talks to the gate (imud.gate), and the XPUB listens on a
private ipc:// path behind it: libzmq keeps every prefix a peer sends in a
trie, in the thread that sends the rows, and only the gate can keep a
flood of them from it. Here, and alone where there is no gate (ipc://,
CURVE): a frame longer than ``imud.gate.MAX_FRAME`` bytes ends that peer's
connection in libzmq (ZMQ_MAXMSGSIZE); one pass reads at most
``SUB_BUDGET_S`` of subscriptions, so a flood never holds up the rows; equal
prefixes of one pass are answered once, and a prefix gets at most one round
of last values per ``LAST_VALUE_GAP_S`` (a later request waits for the next
round, it is not dropped). libzmq does not tell which peer a subscription
came from, so these limits hold per prefix: whatever any number of peers
send, re-sends stay below (prefixes of the topics) / LAST_VALUE_GAP_S rounds
a second.

Subscriptions are applied by hand (ZMQ_XPUB_MANUAL): a prefix enters the
socket's subscription trie only when some topic the daemon can publish
(``devices``: its devices' topics and the heartbeat) starts with it. A
prefix that no topic has matches nothing anyway, so it is read and dropped
(without the gate libzmq has stored it by then, until the peer leaves).
"""

from __future__ import annotations

import logging
import shutil
import time

import numpy as np
import zmq

from imud import wire
from imud.gate import MAX_FRAME, Gate, private_ipc_path
from imud.security import apply_server, split_tcp

log = logging.getLogger("imud.publisher")

_MORE = int(zmq.NOBLOCK) | int(zmq.SNDMORE)
_LAST = int(zmq.NOBLOCK)
_F8 = np.dtype("<f8")
_pack = wire.HEADER.pack

SUB_BUDGET_S = 0.005      # s of subscription reading per pass of the consumer
LAST_VALUE_GAP_S = 0.1    # s: shortest time between two rounds of last values for one prefix


class Publisher:
    def __init__(self, ctx: zmq.Context, endpoint: str, sndhwm: int, curve=None,
                 simulated: set[str] | frozenset = frozenset(), *, devices, gate: bool = True):
        self.sock = ctx.socket(zmq.XPUB)
        self.sock.linger = 0
        self.sock.sndhwm = sndhwm
        self.sock.setsockopt(zmq.XPUB_VERBOSE, 1)
        self.sock.setsockopt(zmq.XPUB_MANUAL, 1)
        # every prefix of every topic this daemon can send (``devices``: the names of its
        # devices, always given, so no peer's prefix is let through unchecked): the
        # subscriptions worth applying, here and in the gate
        topics = [wire.topic(d, k) for d in devices for k in wire.KIND_NAMES if k != wire.HEARTBEAT] + \
            [wire.topic(wire.HEARTBEAT_DEVICE, wire.HEARTBEAT)]
        self.prefixes = {t[:k] for t in topics for k in range(len(t) + 1)}
        self.sock.setsockopt(zmq.MAXMSGSIZE, MAX_FRAME)   # longer: libzmq ends that connection
        if curve is not None:
            apply_server(self.sock, curve)
        # without CURVE any peer may connect to a tcp:// endpoint: the gate (imud.gate) stands
        # in front of the XPUB, which listens on a private ipc:// path (``gate``: daemon.pub_gate)
        self.gate, self._ipc_dir = None, None
        hp = split_tcp(endpoint) if curve is None and gate else None
        if hp is None:
            self.sock.bind(endpoint)
            self.endpoint = self.sock.getsockopt_string(zmq.LAST_ENDPOINT)
        else:
            self._ipc_dir, path = private_ipc_path()
            try:
                self.sock.bind("ipc://" + path)
                self.gate = Gate(hp[0], 0 if hp[1] == "*" else int(hp[1]), path, self.prefixes)
            except (OSError, zmq.ZMQError):   # the gate's bind is Python's: an OSError
                self.close()
                raise
            self.endpoint = self.gate.endpoint
            self.gate.start()
        # devices whose messages carry FLAG_SIMULATED; the heartbeat does when any does
        self.simulated = set(simulated)
        self._seq: dict[bytes, int] = {}
        self._last: dict[bytes, list] = {}
        self._asked: dict[bytes, None] = {}        # prefixes waiting for their round
        self._next_round: dict[bytes, float] = {}  # prefix -> earliest time of its next round
        self.sent = 0
        self.errors = 0
        self.subscriptions = 0
        self.last_value_sends = 0
        self.native = None   # imud.consumer.Consumer sending rows on this socket
        self.utc_offset_ns = 0   # Unix time minus CLOCK_MONOTONIC (imud.daemon.clock), in every header

    # ----------------------------------------------------------------- sending
    def _send(self, topic: bytes, kind: int, flags: int, first_seq: int, n_rows: int,
              n_cols: int, ns_first: int, ns_last: int, payload: bytes) -> None:
        # runs several times per sample: one dict look-up, the header packed in place
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        header = _pack(wire.MAGIC, wire.PROTOCOL_VERSION, kind, flags, seq, first_seq,
                       n_rows, n_cols, ns_first, ns_last, time.monotonic_ns(), self.utc_offset_ns)
        self._last[topic] = (header, payload)
        try:
            self._send3(topic, header, payload)
            self.sent += 1
        except zmq.ZMQError:
            self.errors += 1

    def _send3(self, topic: bytes, header: bytes, payload: bytes) -> None:
        # plain int flags: pyzmq's send_multipart ORs enum flags per frame, which
        # costs more than the send itself at a few hundred messages a second
        send = self.sock.send
        send(topic, _MORE)
        send(header, _MORE)
        send(payload, _LAST)

    def _flags(self, device: str) -> int:
        sim = self.simulated and (device in self.simulated or device == wire.HEARTBEAT_DEVICE)
        return wire.FLAG_SIMULATED if sim else 0

    def rows(self, device: str, kind: int, rows: np.ndarray, first_seq: int,
             ns_first: int, ns_last: int, topic: bytes | None = None, flags: int = 0) -> None:
        if rows.dtype != _F8 or not rows.flags.c_contiguous:
            rows = np.ascontiguousarray(rows, dtype=_F8)
        self._send(topic or wire.topic(device, kind), kind, flags | self._flags(device),
                   first_seq, rows.shape[0], rows.shape[1], ns_first, ns_last, rows.tobytes())

    def json(self, device: str, kind: int, obj: dict, ns: int = 0) -> None:
        self._send(wire.topic(device, kind), kind, wire.FLAG_JSON | self._flags(device), -1,
                   0, 0, ns, ns, wire.encode_json(obj))

    # ----------------------------------------------------------- subscriptions
    def _last_values(self) -> list:
        last = list(self._last.items())
        if self.native is not None:
            last += [(t, (h, p)) for t, h, p in self.native.last_values()]
        return last

    def _last_topics(self) -> list:
        """The topics of _last_values(), without copying their messages."""
        return list(self._last) + (self.native.last_topics() if self.native is not None else [])

    def poll_subscriptions(self) -> None:
        """Answer new subscriptions with the last value of each matching topic (bounded
        work per call: see the module's docstring)."""
        if self.sock.getsockopt(zmq.EVENTS) & zmq.POLLIN:   # no exception per idle call
            self._read_subscriptions()
        if self._asked:
            self._answer(time.monotonic())

    def _read_subscriptions(self) -> None:
        recv, asked, prefixes = self.sock.recv, self._asked, self.prefixes
        topics = None
        end = time.perf_counter() + SUB_BUDGET_S
        n = 0
        while True:
            try:
                msg = recv(zmq.NOBLOCK)
            except zmq.Again:
                break
            n += 1
            sub, prefix = msg[:1] == b"\x01", msg[1:]
            if sub:
                self.subscriptions += 1
            # a prefix no topic has matches nothing this daemon sends: never into the trie;
            # neither does what is not a subscription or a cancel (a data message of an XSUB)
            if prefix in prefixes and (sub or msg[:1] == b"\x00"):
                # for the peer of the message just read (ZMQ_XPUB_MANUAL)
                self.sock.setsockopt(zmq.SUBSCRIBE if sub else zmq.UNSUBSCRIBE, prefix)
                if sub and prefix not in asked:
                    if topics is None:
                        topics = self._last_topics()
                    # only a prefix that some topic has gets a round (and a slot here)
                    if any(t.startswith(prefix) for t in topics):
                        asked[prefix] = None
            if n % 256 == 0 and time.perf_counter() > end:
                break   # the rest waits for the next pass: the rows go first

    def _answer(self, now: float) -> None:
        due = [p for p in self._asked if self._next_round.get(p, 0.0) <= now]
        if not due:
            return
        last = self._last_values()
        for prefix in due:
            del self._asked[prefix]
            self._next_round[prefix] = now + LAST_VALUE_GAP_S
            for topic, (header, payload) in last:
                if topic.startswith(prefix):
                    h = bytearray(header)
                    h[7] |= wire.FLAG_LAST_VALUE
                    try:
                        self._send3(topic, bytes(h), payload)
                        self.last_value_sends += 1
                    except zmq.ZMQError:
                        self.errors += 1

    def set_utc_offset(self, offset_ns: int) -> None:
        self.utc_offset_ns = int(offset_ns)
        if self.native is not None:
            self.native.set_utc_offset(offset_ns)

    def counters(self) -> dict:
        sent, errors, topics = self.sent, self.errors, len(self._seq)
        if self.native is not None:
            sent += self.native.sent
            errors += self.native.errors
            topics += self.native.topics_sent
        out = {"endpoint": self.endpoint, "sent": sent, "errors": errors,
               "subscriptions": self.subscriptions, "last_value_sends": self.last_value_sends,
               "topics": topics}
        if self.gate is not None:
            out["gate"] = self.gate.counters()
        return out

    def close(self) -> None:
        if self.gate is not None:
            self.gate.close()
            self.gate = None
        self.sock.close(0)
        if self._ipc_dir is not None:
            shutil.rmtree(self._ipc_dir, ignore_errors=True)
            self._ipc_dir = None
