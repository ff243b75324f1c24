"""The publisher in-process: a stalled subscriber is dropped to, never waited for;
last values answer a new subscription."""

from __future__ import annotations

import time

import numpy as np
import pytest
import zmq

from imud import wire
from imud.client import Subscriber
from pubsub import first_message, until
from imud.publisher import Publisher


@pytest.fixture
def ctx():
    """A context of the test's own, destroyed without lingering afterwards."""
    c = zmq.Context()
    yield c
    c.destroy(0)


def test_stalled_subscriber_is_dropped_to_and_a_reader_loses_nothing(ctx):
    pub = Publisher(ctx, "tcp://127.0.0.1:*", sndhwm=1000, devices=["imu0"])
    stalled = Subscriber(pub.endpoint, ctx=ctx, rcvhwm=1, rcvbuf=2048)
    reader = Subscriber(pub.endpoint, ctx=ctx)
    assert until(lambda: pub.subscriptions == 2, pub=pub)
    rows = np.zeros((16, len(wire.COLUMNS[wire.RAW])))
    got = 0
    for i in range(6000):                  # 8.6 MB, far beyond any socket buffer
        rows[:, 0] = np.arange(16 * i, 16 * i + 16)
        pub.rows("imu0", wire.RAW, rows, 16 * i, 1, 2)   # returns at once, never blocks
        # The reader keeps up: it takes each message before the next is sent. Draining
        # without waiting let a loaded CI host fall 1000 messages behind and drop.
        if reader.recv(5000) is not None:
            got += 1
    while reader.recv(200) is not None:
        got += 1
    assert pub.errors == 0 and pub.sent == 6000
    assert got == 6000 and reader.lost == 0
    n = 0
    while stalled.recv(100) is not None:
        n += 1
    assert n < 6000
    pub.rows("imu0", wire.RAW, rows, 16 * 6000, 1, 2)  # one after the stall: the gap shows
    assert stalled.recv(2000).topic_seq == 6000
    assert stalled.lost == 6000 - n  # the drops, counted by topic_seq


def test_new_subscription_gets_the_last_value_flagged(ctx):
    pub = Publisher(ctx, "tcp://127.0.0.1:*", sndhwm=100, devices=["imu0", "imu1"])
    pub.json("imu0", wire.STATUS, {"state": "streaming"})
    pub.json("imu1", wire.STATUS, {"state": "disconnected"})
    sub = Subscriber(pub.endpoint, topics=("imud/imu1/",), ctx=ctx)
    m = first_message(pub, sub)
    assert m.topic == "imud/imu1/status" and m.last_value and m.data == {"state": "disconnected"}
    assert m.topic_seq == 0
    assert sub.recv(100) is None  # imu0 not asked for


@pytest.mark.parametrize("gate", [True, False], ids=["tcp-through-the-gate", "ipc-direct"])
def test_subscriptions_are_applied_by_hand_and_only_for_the_daemons_topics(ctx, tmp_path, gate):
    """A prefix that none of the topics has (a flood of them fills libzmq's trie) never
    reaches the trie: on tcp:// the gate drops it before the XPUB (imud.gate); on ipc://
    (no gate) XPUB_MANUAL: the publisher reads it and applies only the others itself."""
    endpoint = "tcp://127.0.0.1:*" if gate else f"ipc://{tmp_path}/pub"
    pub = Publisher(ctx, endpoint, sndhwm=1000, devices=["imu0"])
    assert (pub.gate is not None) == gate
    wanted = Subscriber(pub.endpoint, topics=("imud/imu0/st",), ctx=ctx)
    other = Subscriber(pub.endpoint, topics=("x" * 100, "imud/imu0/status/longer"), ctx=ctx)

    assert until(lambda: pub.subscriptions == (1 if gate else 3), pub=pub)   # read: all three, or the one the gate let through
    if gate:
        assert pub.counters()["gate"]["dropped"] == 2 and pub.counters()["gate"]["passed"] == 1
    time.sleep(0.2)
    pub.poll_subscriptions()
    pub.json("imu0", wire.STATUS, {"state": "streaming"})
    got = wanted.recv(2000)
    assert got is not None and got.topic == "imud/imu0/status"
    assert other.recv(300) is None
    wanted.sock.setsockopt(zmq.UNSUBSCRIBE, b"imud/imu0/st")
    # a subscription after the cancel, on the same connection: once the publisher has read
    # it, it has read and applied the cancel too (the status matches neither)
    n = pub.subscriptions
    wanted.sock.setsockopt(zmq.SUBSCRIBE, b"imud/imu0/raw")
    assert until(lambda: pub.subscriptions == n + 1, pub=pub)
    pub.json("imu0", wire.STATUS, {"state": "streaming"})
    assert wanted.recv(300) is None
