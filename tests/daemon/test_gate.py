"""The data socket's gate (imud.gate) with real peers: libzmq subscribers and raw ZMTP
spoken by hand, against a real Publisher in front of its XPUB."""

from __future__ import annotations

import errno
import logging
import os
import socket
import stat
import threading
import time

import numpy as np
import pytest
import zmq

from imud import gate as gate_mod
from imud import wire
from imud.client import Subscriber
from pubsub import first_message, until
from imud.publisher import Publisher
from imud.security import LogLimiter, is_loopback_host

GREETING_30 = b"\xff" + bytes(8) + b"\x7f\x03\x00NULL" + bytes(16) + b"\x00" + bytes(31)
READY_SUB = b"\x04\x19\x05READY\x0bSocket-Type\x00\x00\x00\x03SUB"


@pytest.fixture
def pub():
    ctx = zmq.Context()
    p = Publisher(ctx, "tcp://127.0.0.1:*", sndhwm=1000, devices=["imu0"])
    yield p
    p.close()
    ctx.destroy(0)


def raw_peer(pub: Publisher, greeting: bytes = GREETING_30 + READY_SUB) -> socket.socket:
    host, port = pub.endpoint[len("tcp://"):].rsplit(":", 1)
    c = socket.create_connection((host, int(port)))
    c.sendall(greeting)
    c.settimeout(3.0)
    return c


def frame(body: bytes, flags: int = 0) -> bytes:
    return bytes([flags]) + bytes([len(body)]) + body if len(body) < 256 else \
        bytes([flags | 0x02]) + len(body).to_bytes(8, "big") + body


def closed_by_gate(c: socket.socket) -> bool:
    """The gate closed this connection (what the XPUB sent before may still come)."""
    try:
        while True:
            data = c.recv(65536)
            if not data:
                return True
    except socket.timeout:
        return False
    except ConnectionResetError:
        return True


def test_only_the_topics_prefixes_pass_and_a_repeat_once_per_gap(pub):
    c = raw_peer(pub)
    c.sendall(frame(b"\x01imud/imu0/") * 5 + frame(b"\x01imud/imu0/raw/longer") + frame(b"\x01nope")
              + frame(b"\x00imud/imu1/"))       # a cancel of what it never subscribed
    g = pub.gate
    assert until(lambda: g.counters()["dropped"] == 7 and pub.subscriptions == 1, pub=pub)
    assert g.counters()["passed"] == 1
    time.sleep(gate_mod.REPEAT_GAP_S + 0.05)
    c.sendall(frame(b"\x01imud/imu0/"))         # asks for the last values again: passes
    assert until(lambda: pub.subscriptions == 2, pub=pub)
    c.sendall(frame(b"\x00imud/imu0/"))         # its cancel passes too
    assert until(lambda: g.counters()["passed"] == 3, pub=pub)
    c.close()


def test_a_libzmq_subscriber_gets_rows_and_last_values_through_the_gate(pub):
    pub.json("imu0", wire.STATUS, {"state": "streaming"})
    with Subscriber(pub.endpoint, topics=("imud/imu0/",)) as sub:
        m = first_message(pub, sub)
        assert m.last_value and m.data == {"state": "streaming"}   # a 3.1 SUBSCRIBE command passed
        rows = np.arange(20.0).reshape(2, 10)
        pub.rows("imu0", wire.RAW, rows, 0, 1, 2)
        got = sub.recv(2000)
        assert got.topic == "imud/imu0/raw" and np.array_equal(got.rows, rows)


@pytest.mark.parametrize("what, data", [
    ("HTTP", b"GET / HTTP/1.1\r\nHost: x\r\n\r\n"),
    ("ZMTP 2", b"\xff" + bytes(8) + b"\x7f\x01\x02" + bytes(60)),
    ("PLAIN", b"\xff" + bytes(8) + b"\x7f\x03\x00PLAIN" + bytes(15) + b"\x00" + bytes(31)),
    ("data message", GREETING_30 + READY_SUB + frame(b"hello")),
    ("multi-part", GREETING_30 + READY_SUB + frame(b"\x01imud/", 0x01) + frame(b"x")),
    ("frame over 1024", GREETING_30 + READY_SUB + frame(b"\x01" + b"a" * 2000)),
    ("2**60 bytes", GREETING_30 + READY_SUB + b"\x02" + (1 << 60).to_bytes(8, "big")),
    ("reserved flags", GREETING_30 + READY_SUB + frame(b"\x01imud/", 0x10)),
    ("unknown command", GREETING_30 + READY_SUB + frame(b"\x04JOIN", 0x04)),
])
def test_what_a_subscriber_does_not_send_closes_that_connection_only(pub, what, data):
    healthy = Subscriber(pub.endpoint, topics=("imud/imu0/raw",))
    assert until(lambda: pub.subscriptions == 1, pub=pub)
    c = raw_peer(pub, data)
    assert closed_by_gate(c), what
    c.close()
    assert pub.gate.counters()["refused"] == 1
    pub.rows("imu0", wire.RAW, np.zeros((1, 10)), 0, 1, 2)
    assert healthy.recv(2000) is not None
    healthy.close()


def test_a_peer_refused_in_a_loop_is_counted_every_time_and_logged_once_a_minute(pub, caplog):
    caplog.set_level(logging.INFO, logger="imud.gate")
    for _ in range(50):
        c = raw_peer(pub, b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")
        assert closed_by_gate(c)
        c.close()
    assert until(lambda: pub.gate.counters()["refused"] == 50)
    said = [r.getMessage() for r in caplog.records if r.name == "imud.gate"]
    assert len(said) == 1 and "closed the connection of 127.0.0.1" in said[0], said


def test_a_log_limiter_speaks_once_per_interval_and_then_tells_how_often_it_kept_quiet():
    said = LogLimiter(every=60.0, most=2)
    assert said.due("a", 0.0) == 0
    assert [said.due("a", t) for t in (1.0, 2.0, 59.0)] == [None, None, None]
    assert said.due("a", 60.0) == 3 and said.due("a", 61.0) is None
    assert said.due("b", 61.0) == 0 and said.due("c", 200.0) == 0   # the quiet ones forgotten
    assert said.due("a", 201.0) == 0


def test_a_flood_is_read_at_the_frame_rate_and_held_in_tcp(pub):
    """...while rows flow to another subscriber all the time (they keep the gate's
    pump busy: a throttled peer must still be read again when its time comes)."""
    healthy = Subscriber(pub.endpoint, topics=("imud/imu0/raw",))
    assert until(lambda: pub.subscriptions == 1, pub=pub)
    c = raw_peer(pub)
    c.setblocking(False)
    burst = frame(b"\x01imud/") * 20000
    sent, rows, t0 = 0, 0, time.monotonic()
    while time.monotonic() - t0 < 1.5:      # as much as TCP takes in 1.5 s
        try:
            sent += c.send(burst)
        except BlockingIOError:
            pass
        pub.rows("imu0", wire.RAW, np.zeros((1, 10)), rows, 1, 2)
        rows += 1
        time.sleep(0.004)
    elapsed = time.monotonic() - t0
    n = pub.gate.counters()
    read = n["passed"] + n["dropped"]
    assert sent // 3 > 2 * read                 # far more sent than read: TCP holds the rest
    assert 0.5 * gate_mod.FRAMES_PER_S * elapsed < read <= gate_mod.FRAMES_PER_S * (elapsed + 1.5)
    got = 0
    while healthy.recv(200) is not None:
        got += 1
    assert got == rows and healthy.lost == 0
    healthy.close()
    assert n["throttled"] > 0 and n["passed"] <= 1 + elapsed / gate_mod.REPEAT_GAP_S + 2
    peer = next(iter(pub.gate.peers.values()))
    assert len(peer.inbuf) <= 2 * (1 << 16)     # what the gate holds for it stays bounded
    c.close()


def test_a_throttled_peers_frames_wait_for_its_turn_and_its_wait_counts_once():
    g = gate_mod.Gate("127.0.0.1", 0, "/nonexistent", {b"imud/"})
    try:
        peer = gate_mod._Peer(None, None, "192.0.2.1", time.monotonic())
        peer.greeted_n = peer.from_inner = gate_mod._GREETING
        peer.inbuf += frame(b"\x01imud/") * 3
        peer.bucket.tokens = 0.0                  # out of tokens: throttled
        g._parse(peer)
        assert peer.throttled and g.stats["throttled"] == 1 and len(peer.inbuf) == 3 * 8
        peer.bucket.tokens = peer.bucket.burst   # tokens again, but not its turn yet
        for _ in range(5):                        # more of the XPUB's bytes for it, say
            g._parse(peer)
        assert g.stats["throttled"] == 1 and len(peer.inbuf) == 3 * 8 and not peer.to_inner
    finally:
        g.close()


def test_a_peers_unparsed_bytes_stay_within_64_kib():
    """docs/protocol.md, "Limits": nothing is buffered for a peer beyond 64 KiB."""
    g = gate_mod.Gate("127.0.0.1", 0, "/nonexistent", {b"imud/"})
    mine, theirs = socket.socketpair()
    try:
        theirs.setblocking(False)
        sent = 0
        while sent < 2 * gate_mod._CHUNK:
            try:
                sent += theirs.send(bytes(4096))
            except BlockingIOError:
                break
        assert sent > gate_mod._CHUNK
        peer = gate_mod._Peer(mine, socket.socket(socket.AF_UNIX), "192.0.2.1", time.monotonic())
        peer.greeted_n = peer.from_inner = gate_mod._GREETING
        peer.throttled = True                     # its frames wait: the bytes pile up
        peer.inbuf += bytes(gate_mod._CHUNK - 100)
        g.peers[mine] = peer
        g._serve(peer, "peer", gate_mod._IN)
        assert len(peer.inbuf) == gate_mod._CHUNK and not peer.mask_peer & gate_mod._IN
    finally:
        g.close()                                 # closes the peer's sockets too
        theirs.close()


def test_connections_beyond_the_limit_are_closed_at_once(pub, monkeypatch):
    monkeypatch.setattr(gate_mod, "MAX_PEERS", 3)
    peers = [raw_peer(pub) for _ in range(3)]
    assert until(lambda: pub.gate.counters()["peers"] == 3)
    extra = raw_peer(pub)
    assert closed_by_gate(extra)
    assert pub.gate.counters()["refused"] == 1
    for c in peers + [extra]:
        c.close()
    assert until(lambda: pub.gate.counters()["peers"] == 0)


@pytest.mark.parametrize("err, pauses", [
    (errno.ECONNABORTED, False), (errno.EPROTO, False), (errno.ETIMEDOUT, False),
    (errno.EMFILE, True), (errno.ENFILE, True), (errno.ENOBUFS, True), (errno.ENOMEM, True),
])
def test_accept_pauses_for_want_of_resources_not_for_a_connection_gone_while_pending(err, pauses):
    g = gate_mod.Gate("127.0.0.1", 0, "/nonexistent", set())
    real, calls = g.listener, []

    class Listener:
        def accept(self):
            calls.append(1)
            raise OSError(err, os.strerror(err)) if len(calls) == 1 else BlockingIOError()

    g.listener = Listener()
    try:
        g._accept()
        assert (g._listen_again is not None) == pauses
        assert len(calls) == (1 if pauses else 2)   # a connection gone: on to the next at once
    finally:
        g.listener = real
        g.close()


@pytest.mark.parametrize("host, local", [
    ("127.0.0.1", True), ("127.3.2.1", True), ("::1", True), ("::1%lo", True), ("localhost", True),
    ("192.0.2.1", False), ("fe80::1%eth0", False), ("::", False), ("eth0", False),
])
def test_the_per_host_limit_spares_this_hosts_own_addresses_only(host, local):
    assert is_loopback_host(host) is local


def test_close_leaves_a_gate_thread_that_does_not_stop_its_sockets(monkeypatch, caplog):
    monkeypatch.setattr(gate_mod, "STOP_WAIT_S", 0.1)
    g = gate_mod.Gate("127.0.0.1", 0, "/nonexistent", set())
    stuck, release = threading.Event(), threading.Event()

    def once():
        stuck.set()
        release.wait(10)

    g._once = once
    g.start()
    assert stuck.wait(5)
    with caplog.at_level(logging.WARNING, "imud.gate"):
        g.close()
    assert "did not stop" in caplog.text and g.listener.fileno() >= 0   # not closed under it
    release.set()
    g.thread.join(5)
    g.close()                                     # stopped now: closed
    assert g.listener.fileno() == -1


def test_bind_addresses_like_libzmq():
    assert gate_mod.bind_address("*") == (socket.AF_INET, "0.0.0.0")
    assert gate_mod.bind_address("127.0.0.1") == (socket.AF_INET, "127.0.0.1")
    assert gate_mod.bind_address("::1") == (socket.AF_INET6, "::1")
    assert gate_mod.bind_address("lo") == (socket.AF_INET, "127.0.0.1")   # an interface
    assert gate_mod.bind_address("localhost") == (socket.AF_INET, "127.0.0.1")   # IPv4 first


def test_ipc_and_pub_gate_off_bind_the_xpub_itself(tmp_path):
    ctx = zmq.Context()
    try:
        p = Publisher(ctx, f"ipc://{tmp_path}/pub", sndhwm=10, devices=["imu0"])
        assert p.gate is None and p.endpoint == f"ipc://{tmp_path}/pub" and "gate" not in p.counters()
        p.close()
        p = Publisher(ctx, "tcp://127.0.0.1:*", sndhwm=10, devices=["imu0"], gate=False)   # daemon.pub_gate: false
        assert p.gate is None and "gate" not in p.counters()
        with Subscriber(p.endpoint, topics=("imud/",)) as sub:
            assert until(lambda: p.subscriptions == 1, pub=p)
            p.json("imu0", wire.STATUS, {"state": "streaming"})
            assert sub.recv(2000) is not None
        p.close()
    finally:
        ctx.destroy(0)


def test_the_xpubs_ipc_path_is_private_and_removed(pub):
    path = pub.gate.ipc_path
    assert stat.S_IMODE(os.stat(os.path.dirname(path)).st_mode) == 0o700
    pub.close()
    assert not os.path.exists(os.path.dirname(path))


def test_many_flooding_peers_share_one_budget_and_each_gets_its_turn(monkeypatch):
    monkeypatch.setattr(gate_mod, "ALL_FRAMES_PER_S", 2000)
    ctx = zmq.Context()
    p = Publisher(ctx, "tcp://127.0.0.1:*", sndhwm=1000, devices=["imu0"])
    try:
        peers = [raw_peer(p) for _ in range(8)]
        for c in peers:
            c.setblocking(False)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.5:
            for c in peers:
                try:
                    c.send(frame(b"\x01nope") * 5000)
                except BlockingIOError:
                    pass
            time.sleep(0.01)
        elapsed = time.monotonic() - t0
        n = p.gate.counters()
        assert n["dropped"] <= 2000 * elapsed + 20 * gate_mod.RESUME_FRAMES + 8 * 2 * gate_mod.RESUME_FRAMES
        assert n["dropped"] > 1000                  # read all the while, not stalled
        # a well-behaved subscriber that comes now still gets its subscription through
        with Subscriber(p.endpoint, topics=("imud/imu0/raw",)) as sub:
            assert until(lambda: p.subscriptions == 1, timeout=10.0, pub=p)
            p.rows("imu0", wire.RAW, np.zeros((1, 10)), 0, 1, 2)
            assert sub.recv(2000) is not None
        for c in peers:
            c.close()
    finally:
        p.close()
        ctx.destroy(0)


def test_a_fault_of_the_gate_closes_that_connection_and_the_gate_goes_on(pub, monkeypatch):
    real = gate_mod.Gate._subscription

    def faulty(self, peer, subscribe, prefix, raw, now):
        if prefix == b"imud/imu0/o":
            raise RuntimeError("a bug")
        return real(self, peer, subscribe, prefix, raw, now)

    monkeypatch.setattr(gate_mod.Gate, "_subscription", faulty)
    c = raw_peer(pub)
    c.sendall(frame(b"\x01imud/imu0/o"))
    assert closed_by_gate(c)
    c.close()
    with Subscriber(pub.endpoint, topics=("imud/imu0/raw",)) as sub:
        assert until(lambda: pub.subscriptions == 1, pub=pub)
        pub.rows("imu0", wire.RAW, np.zeros((1, 10)), 0, 1, 2)
        assert sub.recv(2000) is not None
