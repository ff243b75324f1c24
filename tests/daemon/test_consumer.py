"""imud.consumer against real rings, real cores and a real XPUB socket on loopback.

What a subscriber decodes must be, bit for bit, what a separate Core gives
for the same samples (the jitted loop runs the same kernel call); the loop
returns to Python for exactly the reasons it names (R_*), keeps history and
last values for Python, and never waits for a subscriber.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import zmq

from imud import consumer as C
from imud import wire
from imud.client import Subscriber
from pubsub import first_message
from imud.core.params import CoreParams
from imud.core.calibration import Calibration
from imud import schema as L
from imud.core.pipeline import Core
from imud.devices.sensor_model import sensor_samples
from imud.devices.trajectories import make_trajectory
from imud.publisher import Publisher
from imud.ring import Ring, Wake

RATE = 250.0
SUB_EVERY = 1_000_000     # ns between looks for subscriptions inside run()
T0_NS = 5_000_000_000_000  # host_ns of the first sample pushed (CLOCK_MONOTONIC-like)
DT_NS = 4_000_000          # 250 Hz

# wire columns of orientation / motion in the core's output (seq is column 0 of the message)
ORI_OUT = [L.OUT[c] for c in wire.COLUMNS[wire.ORIENTATION][1:]]
MOT_OUT = [L.OUT[c] for c in wire.COLUMNS[wire.MOTION][1:]]
KIND_OF = {"raw": wire.RAW, "orientation": wire.ORIENTATION, "motion": wire.MOTION}


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal shape and identical float64 bits (NaN included)."""
    a = np.ascontiguousarray(a, np.float64)
    b = np.ascontiguousarray(b, np.float64)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def samples(seed: int = 3) -> np.ndarray:
    """A realistic block at 250 Hz: 1.5 s rest, the sensor turned over (up to ~6 rad/s)
    while moving, 1.5 s rest; some samples without a magnetometer reading and one glitch."""
    traj = make_trajectory("kuka_offset_semicircle", RATE, rest_before=1.5, rest_after=1.5)
    x = sensor_samples(traj, seed=seed)
    x[::7, L.IN_MAG] = np.nan          # every 7th sample: no mag reading
    x[100:130, L.IN_MAG] = np.nan      # and a longer stretch
    x[250, 1] = np.nan                 # a bad acc value (skipped by the core)
    return x


def reference(x: np.ndarray, core: Core | None = None):
    """(out, segs) of a separate Core with the default config over ``x`` in one call."""
    return (core or Core(CoreParams(), RATE)).process(x)


def host_ns(i):
    return T0_NS + np.asarray(i, np.int64) * DT_NS


class Rig:
    """An XPUB on 127.0.0.1 (XPUB_VERBOSE, like imud.publisher), rings with their cores
    and counters, and the Consumer sending on that socket."""

    def __init__(self, ctx, names=("imu0",), capacity=4096, sndhwm=100000, sndbuf=-1,
                 n_extra=0):
        self.ctx = ctx
        self.xpub = ctx.socket(zmq.XPUB)
        self.xpub.linger = 0
        self.xpub.sndhwm = sndhwm
        self.xpub.sndbuf = sndbuf
        self.xpub.setsockopt(zmq.XPUB_VERBOSE, 1)
        self.xpub.bind("tcp://127.0.0.1:*")
        self.endpoint = self.xpub.getsockopt_string(zmq.LAST_ENDPOINT)
        self.wake = Wake()
        self.names = list(names)
        self.rings = [Ring(capacity, n_extra=n_extra, wake=self.wake) for _ in names]
        self.cores = [Core(CoreParams(), RATE) for _ in names]
        self.counters = [C.new_counters() for _ in names]
        self.consumer = C.Consumer(self.names, self.rings, self.cores, self.counters, self.wake,
                                   self.xpub.underlying)

    def subscriber(self, topics=("",), **kw) -> Subscriber:
        """A Subscriber whose subscriptions have all reached the XPUB (read off it here,
        so run() sees no pending subscription)."""
        sub = Subscriber(self.endpoint, topics=topics, ctx=self.ctx, **kw)
        for t in topics:
            assert self.xpub.poll(5000, zmq.POLLIN), "subscription never arrived"
            assert self.xpub.recv() == b"\x01" + t.encode()
        return sub

    def push(self, d: int, x: np.ndarray, i0: int, seqs=None) -> None:
        """Rows ``x`` into ring ``d``, sample i0 + k at host_ns(i0 + k)."""
        for k in range(len(x)):
            seq = None if seqs is None else int(seqs[k])
            assert self.rings[d].push(x[k], int(host_ns(i0 + k)), seq=seq)

    def run0(self) -> int:
        """One pass (deadline already passed): takes everything waiting."""
        return self.consumer.run(0, SUB_EVERY)

    def close(self) -> None:
        self.xpub.close(0)
        self.wake.close()


@pytest.fixture
def ctx():
    c = zmq.Context()
    yield c
    c.destroy(0)


@pytest.fixture
def rig(ctx):
    r = Rig(ctx)
    yield r
    r.close()


def recv_all(sub: Subscriber, n: int, timeout: float = 5.0) -> list[wire.Message]:
    msgs = []
    deadline = time.monotonic() + timeout
    while len(msgs) < n and time.monotonic() < deadline:
        m = sub.recv(100)
        if m is not None:
            msgs.append(m)
    assert len(msgs) == n, f"received {len(msgs)} of {n} messages"
    assert sub.recv(50) is None, "more messages than expected"
    return msgs


def by_kind(msgs, device="imu0"):
    out = {k: [m for m in msgs if m.topic == f"imud/{device}/{k}"] for k in KIND_OF}
    return out


def expected_rows(x, out, seq):
    seq = np.asarray(seq, np.float64)
    return {"raw": np.column_stack([seq, x]),
            "orientation": np.column_stack([seq, out[:, ORI_OUT]]),
            "motion": np.column_stack([seq, out[:, MOT_OUT]])}


# --------------------------------------------------------------------------- 1. bit for bit
def test_published_rows_are_bit_for_bit_the_cores_output_and_headers_follow_the_blocks(rig):
    sub = rig.subscriber()
    x = samples()
    n = len(x)
    rng = np.random.default_rng(7)
    sizes, i = [], 0
    before = time.monotonic_ns()
    while i < n:
        k = min(int(rng.integers(1, 120)), n - i)
        rig.push(0, x[i:i + k], i)
        why = rig.run0()
        assert why & C.R_STATUS == 0 and why & C.R_ALERT == 0
        sizes.append(k)
        i += k
    assert rig.run0() == C.R_DEADLINE    # nothing left: no message, no reason
    after = time.monotonic_ns()
    nb = len(sizes)
    msgs = recv_all(sub, 3 * nb)
    out, _ = reference(x)
    want = expected_rows(x, out, np.arange(n))
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    for kind, ms in by_kind(msgs).items():
        assert len(ms) == nb
        assert [m.topic_seq for m in ms] == list(range(nb))
        assert [m.first_seq for m in ms] == starts.tolist()
        assert [m.rows.shape[0] for m in ms] == sizes
        assert [m.host_ns_first for m in ms] == host_ns(starts).tolist()
        assert [m.host_ns_last for m in ms] == host_ns(starts + np.array(sizes) - 1).tolist()
        assert all(before <= m.pub_ns <= after for m in ms)
        assert all(m.flags == 0 and m.columns == wire.COLUMNS[KIND_OF[kind]] for m in ms)
        assert same_bits(np.concatenate([m.rows for m in ms]), want[kind]), kind
    cnt = rig.counters[0]
    assert cnt[C.C_SAMPLES] == n and cnt[C.C_BLOCKS] == nb and cnt[C.C_NEXT_SEQ] == n
    assert cnt[C.C_SEQ_GAPS] == 0 and cnt[C.C_OVERRUNS] == 0
    assert rig.consumer.sent == 3 * nb and rig.consumer.errors == 0
    # the consumer's core went through the same states as the reference
    ref = Core(CoreParams(), RATE)
    reference(x, ref)
    assert rig.cores[0].snapshot() == ref.snapshot()


def test_a_producer_thread_pushing_while_run_waits_gives_the_same_bits(rig):
    """The live arrangement: the driver pushes from its thread (each push signals the
    eventfd), run() serves it without the GIL until its deadline."""
    sub = rig.subscriber()
    x = samples(seed=11)
    n = len(x)

    def produce():
        for i in range(n):
            rig.push(0, x[i:i + 1], i)
            if i % 40 == 0:
                time.sleep(0.001)

    t = threading.Thread(target=produce)
    whys = []
    t.start()
    deadline = time.monotonic() + 20
    while rig.counters[0][C.C_SAMPLES] < n and time.monotonic() < deadline:
        whys.append(rig.consumer.run(time.monotonic_ns() + 50_000_000, SUB_EVERY))
    t.join()
    assert rig.counters[0][C.C_SAMPLES] == n
    nb = int(rig.counters[0][C.C_BLOCKS])
    assert sum(1 for w in whys if w & C.R_FIRST) == 1
    msgs = recv_all(sub, 3 * nb)
    out, _ = reference(x)
    want = expected_rows(x, out, np.arange(n))
    for kind, ms in by_kind(msgs).items():
        assert [m.topic_seq for m in ms] == list(range(nb))
        assert same_bits(np.concatenate([m.rows for m in ms]), want[kind]), kind
    assert rig.counters[0][C.C_SEQ_GAPS] == 0


def test_extra_columns_of_a_ring_travel_in_the_raw_rows_only(ctx):
    r = Rig(ctx, n_extra=4)
    try:
        sub = r.subscriber()
        x = samples()[:50]
        extra = np.arange(200.0).reshape(50, 4)
        for i in range(50):
            assert r.rings[0].push(x[i], int(host_ns(i)), extra=extra[i])
        r.run0()
        ms = by_kind(recv_all(sub, 3))
        out, _ = reference(x)
        assert same_bits(ms["raw"][0].rows, np.column_stack([np.arange(50.0), x, extra]))
        assert ms["raw"][0].columns[-4:] == ["extra0", "extra1", "extra2", "extra3"]
        assert same_bits(ms["motion"][0].rows, expected_rows(x, out, np.arange(50))["motion"])
    finally:
        r.close()


# --------------------------------------------------------------------------- 2. return reasons
def test_deadline_with_nothing_to_do_returns_at_the_deadline(rig):
    rig.wake.clear()
    until = time.monotonic_ns() + 80_000_000
    why = rig.consumer.run(until, SUB_EVERY)
    back = time.monotonic_ns()
    assert why == C.R_DEADLINE
    assert back >= until                         # never before it
    assert back - until < 1_000_000_000          # nor long after (generous: busy machines)
    assert rig.consumer.sent == 0


def test_an_alert_from_another_thread_ends_a_far_deadline(rig):
    rig.wake.clear()
    t = threading.Timer(0.05, rig.wake.alert)
    start = time.monotonic()
    t.start()
    why = rig.consumer.run(time.monotonic_ns() + 60_000_000_000, SUB_EVERY)
    took = time.monotonic() - start
    t.join()
    assert why == C.R_ALERT
    assert took < 10.0      # not the 60 s deadline: run() released the GIL and woke
    # run() clears the flag first: the next call waits for its own deadline again
    assert rig.consumer.run(time.monotonic_ns() + 10_000_000, SUB_EVERY) == C.R_DEADLINE


def test_first_publish_is_reported_once(rig):
    x = samples()[:20]
    rig.push(0, x[:5], 0)
    assert rig.run0() == C.R_FIRST
    assert rig.consumer.pub[C.P_FIRST_NS] == host_ns(4)
    rig.push(0, x[5:], 5)
    assert rig.run0() == C.R_DEADLINE
    assert rig.consumer.pub[C.P_FIRST_NS] == host_ns(4)
    assert rig.consumer.sent == 6


def test_seq_gaps_between_and_inside_blocks_are_counted_and_reported(rig):
    x = samples()[:40]
    rig.push(0, x[:10], 0, seqs=range(10))
    assert rig.run0() & C.R_STATUS == 0
    rig.push(0, x[10:15], 10, seqs=range(15, 20))    # 10..14 missing before the block
    assert rig.run0() & C.R_STATUS
    assert rig.counters[0][C.C_SEQ_GAPS] == 5
    rig.push(0, x[15:18], 15, seqs=[20, 23, 24])     # 21, 22 missing inside the block
    assert rig.run0() & C.R_STATUS
    assert rig.counters[0][C.C_SEQ_GAPS] == 7
    rig.push(0, x[18:20], 18, seqs=[25, 26])         # no gap: no status
    assert rig.run0() & C.R_STATUS == 0
    assert rig.counters[0][C.C_SEQ_GAPS] == 7
    assert rig.counters[0][C.C_NEXT_SEQ] == 27
    assert rig.counters[0][C.C_SAMPLES] == 20


def test_ring_overruns_are_reported_and_counted_as_gaps(ctx):
    r = Rig(ctx, capacity=16)
    try:
        x = samples()[:40]
        ring = r.rings[0]
        ok = [ring.push(x[i], int(host_ns(i))) for i in range(20)]   # 4 find the ring full
        assert ok == [True] * 16 + [False] * 4
        why = r.run0()
        assert why & C.R_STATUS
        assert r.counters[0][C.C_OVERRUNS] == 4
        assert r.counters[0][C.C_SEQ_GAPS] == 0       # the dropped ones were the last
        r.push(0, x[20:25], 20)                       # seq 20..24: 16..19 never arrived
        assert r.run0() & C.R_STATUS
        assert r.counters[0][C.C_SEQ_GAPS] == 4
        assert r.counters[0][C.C_SAMPLES] == 21
    finally:
        r.close()


def test_a_finished_motion_segment_is_reported_and_taken_once(rig):
    x = samples()
    out, segs = reference(x)
    assert len(segs) == 1
    end = int(np.flatnonzero(out[:, L.OUT["flags"]].astype(np.int64) & L.FLAG_MOTION_END)[0])
    whys = []
    for i0 in range(0, len(x), 100):
        blk = x[i0:i0 + 100]
        rig.push(0, blk, i0)
        whys.append((i0, rig.run0()))
        if i0 <= end < i0 + 100:
            assert whys[-1][1] & C.R_SEGMENT
            assert rig.counters[0][C.C_NSEG] == 1
            got = rig.consumer.take_segments(0)
            assert same_bits(got, segs)
            assert rig.counters[0][C.C_NSEG] == 0
        else:
            assert whys[-1][1] & C.R_SEGMENT == 0
    assert rig.consumer.take_segments(0).shape == (0, L.N_SEG)
    assert rig.counters[0][C.C_SEG_LOST] == 0


def test_pending_subscription_is_reported(rig):
    sub = Subscriber(rig.endpoint, topics=("imud/imu0/",), ctx=rig.ctx)
    try:
        why = 0
        deadline = time.monotonic() + 5
        while not why & C.R_SUBSCRIBE and time.monotonic() < deadline:
            why = rig.consumer.run(time.monotonic_ns() + 20_000_000, SUB_EVERY)
        assert why & C.R_SUBSCRIBE
        assert rig.xpub.recv(zmq.NOBLOCK) == b"\x01imud/imu0/"
        assert rig.consumer.run(time.monotonic_ns() + 5_000_000, SUB_EVERY) == C.R_DEADLINE
    finally:
        sub.close()


def test_an_alert_raised_before_run_is_not_lost(rig):
    # the flag is cleared when run returns, not when it starts: an alert between two runs
    # (a control request after the daemon's serve_pending) makes the next one return at once
    rig.wake.alert()                      # e.g. the control thread, while Python works
    start = time.monotonic()
    why = rig.consumer.run(time.monotonic_ns() + 300_000_000, SUB_EVERY)
    assert why == C.R_ALERT and time.monotonic() - start < 0.25


# --------------------------------------------------------------------------- 3. history
def test_history_keeps_every_sample_taken_while_on_and_nothing_while_off(rig):
    x = samples()
    out, _ = reference(x)
    rig.consumer.keep_history(0, True)
    for i0, k in ((0, 1), (1, 57), (58, 200), (258, 42)):
        rig.push(0, x[i0:i0 + k], i0)
        assert rig.run0() & C.R_HISTORY == 0     # far from half full
    raw, meta, state = rig.consumer.take_history(0)
    assert same_bits(raw, np.column_stack([np.arange(300.0), x[:300]]))
    assert meta.dtype == np.int64
    assert np.array_equal(meta, np.column_stack([host_ns(np.arange(300)), np.arange(300)]))
    assert same_bits(state, out[:300, L.OUT["state"]])
    assert rig.counters[0][C.C_HIST_N] == 0
    # taken: the next take only has what came after
    rig.push(0, x[300:310], 300)
    rig.run0()
    raw, meta, state = rig.consumer.take_history(0)
    assert np.array_equal(meta[:, 1], np.arange(300, 310))
    assert same_bits(state, out[300:310, L.OUT["state"]])
    rig.consumer.keep_history(0, False)
    rig.push(0, x[310:400], 310)
    rig.run0()
    assert rig.counters[0][C.C_HIST_N] == 0
    raw, meta, state = rig.consumer.take_history(0)
    assert raw.shape == (0, 1 + L.N_IN) and meta.shape == (0, 2) and state.shape == (0,)
    assert rig.counters[0][C.C_SAMPLES] == 400


def test_history_half_full_returns_and_overflow_is_counted(ctx):
    r = Rig(ctx, capacity=C.HISTORY_ROWS + 100)
    try:
        r.consumer.keep_history(0, True)
        row = samples()[0]
        half = C.HISTORY_ROWS // 2
        r.push(0, np.tile(row, (half - 1, 1)), 0)
        assert r.run0() & C.R_HISTORY == 0
        r.push(0, row[None], half - 1)
        assert r.run0() & C.R_HISTORY
        r.push(0, np.tile(row, (half + 10, 1)), half)     # 10 more than the history holds
        assert r.run0() & C.R_HISTORY
        assert r.counters[0][C.C_HIST_N] == C.HISTORY_ROWS
        assert r.counters[0][C.C_HIST_LOST] == 10
        raw, meta, _ = r.consumer.take_history(0)
        assert np.array_equal(meta[:, 1], np.arange(C.HISTORY_ROWS))
    finally:
        r.close()


# --------------------------------------------------------------------------- 4. last values
def test_last_values_are_the_last_message_sent_per_topic(ctx):
    r = Rig(ctx, names=("imu0", "imu1"))
    try:
        assert list(r.consumer.last_values()) == [] and r.consumer.last_topics() == []
        sub = r.subscriber()
        x = samples()
        for i0, k in ((0, 30), (30, 7), (37, 55)):
            r.push(0, x[i0:i0 + k], i0)
            r.run0()
        frames = []
        deadline = time.monotonic() + 5
        while len(frames) < 9 and time.monotonic() < deadline:
            if sub.sock.poll(100):
                frames.append(sub.sock.recv_multipart())
        assert len(frames) == 9
        last = {bytes(f[0]): (bytes(f[1]), bytes(f[2])) for f in frames}
        got = list(r.consumer.last_values())
        assert [t for t, _, _ in got] == [wire.topic("imu0", k) for k in C.KINDS]  # imu1: none
        assert r.consumer.last_topics() == [t for t, _, _ in got]
        for topic, header, payload in got:
            assert len(header) == wire.HEADER.size == 64
            assert (header, payload) == last[topic]
            m = wire.decode([topic, header, payload])
            assert m.topic_seq == 2 and m.first_seq == 37 and m.rows.shape[0] == 55
    finally:
        r.close()


def test_a_late_subscriber_gets_the_native_last_values_through_the_publisher(ctx):
    pub = Publisher(ctx, "tcp://127.0.0.1:*", sndhwm=1000, devices=["imu0"])
    wake = Wake()
    try:
        ring, core = Ring(256, wake=wake), Core(CoreParams(), RATE)
        con = C.Consumer(["imu0"], [ring], [core], [C.new_counters()], wake, pub.sock.underlying)
        pub.native = con
        x = samples()[:64]
        for i in range(64):
            ring.push(x[i], int(host_ns(i)))
        con.run(0, SUB_EVERY)
        sub = Subscriber(pub.endpoint, topics=("imud/imu0/motion",), ctx=ctx)
        m = first_message(pub, sub)
        assert m is not None and m.topic == "imud/imu0/motion" and m.last_value
        assert m.topic_seq == 0 and m.first_seq == 0
        out, _ = reference(x)
        assert same_bits(m.rows, expected_rows(x, out, np.arange(64))["motion"])
        assert sub.recv(100) is None     # only the topic asked for
        sub.close()
    finally:
        wake.close()
        pub.close()


# --------------------------------------------------------------------------- 5. runtime bias
def test_runtime_gyro_bias_changes_the_output_exactly_as_subtracting_it_would(rig):
    sub = rig.subscriber()
    x = samples()
    n, cut = len(x), 300
    bias = np.array([0.01, -0.02, 0.005])
    rig.push(0, x[:cut], 0)
    rig.run0()
    rig.cores[0].set_runtime_gyro_bias(bias)     # in place: no refresh needed
    for i0 in range(cut, n, 150):
        rig.push(0, x[i0:i0 + 150], i0)
        rig.run0()
    nb = int(rig.counters[0][C.C_BLOCKS])
    ms = by_kind(recv_all(sub, 3 * nb))
    # the reference: the same core, fed gyr - bias from the cut on
    xb = x.copy()
    xb[cut:, L.IN_GYR] = x[cut:, L.IN_GYR] - bias
    out_b, _ = reference(xb)
    want = expected_rows(x, out_b, np.arange(n))
    for kind in ("orientation", "motion"):
        assert same_bits(np.concatenate([m.rows for m in ms[kind]]), want[kind]), kind
    # raw rows are what the device sent, not calibrated
    assert same_bits(np.concatenate([m.rows for m in ms["raw"]]), want["raw"])
    # and the bias made a difference
    out, _ = reference(x)
    assert not np.array_equal(out[cut:, ORI_OUT], out_b[cut:, ORI_OUT])


def test_runtime_bias_from_the_start_equals_a_calibration_gyro_bias(rig):
    """calibrate_block subtracts the runtime bias and the calibration's the same way: a
    Core built with gyro_bias gives what the consumer's core with the runtime bias does."""
    sub = rig.subscriber()
    x = samples()
    bias = np.array([-0.004, 0.003, 0.02])
    rig.cores[0].set_runtime_gyro_bias(bias)
    for i0 in range(0, len(x), 200):
        rig.push(0, x[i0:i0 + 200], i0)
        rig.run0()
    nb = int(rig.counters[0][C.C_BLOCKS])
    ms = by_kind(recv_all(sub, 3 * nb))
    out_cal, _ = Core(CoreParams(), RATE, Calibration(gyro_bias=bias)).process(x)
    want = expected_rows(x, out_cal, np.arange(len(x)))
    for kind in KIND_OF:
        assert same_bits(np.concatenate([m.rows for m in ms[kind]]), want[kind]), kind
    # zeros switch it off again
    rig.cores[0].set_runtime_gyro_bias(np.zeros(3))
    assert not rig.cores[0].arrays.calib[0]["runtime_bias_on"]


def test_after_reset_or_set_params_the_consumer_serves_the_cores_arrays(rig):
    """Core.reset works in place and Core.set_params(n=...) grows the window (a new
    generation): the consumer runs on the core's arrays, exactly as the Core itself does."""
    sub = rig.subscriber()
    x = samples()
    ref = Core(CoreParams(), RATE)
    rig.push(0, x[:300], 0)
    rig.run0()
    ref.process(x[:300])
    rig.cores[0].reset()
    ref.reset()
    rig.push(0, x[300:600], 300)
    rig.run0()
    out_a, _ = ref.process(x[300:600])
    for core in (rig.cores[0], ref):
        assert core.set_params(core.validate({"n": 50, "beta": 0.05})) == ["window"]
    rig.push(0, x[600:], 600)
    rig.run0()
    out_b, _ = ref.process(x[600:])
    ms = by_kind(recv_all(sub, 9))
    for rows, out, lo in ((1, out_a, 300), (2, out_b, 600)):
        want = expected_rows(x[lo:lo + len(out)], out, lo + np.arange(len(out)))
        for kind in ("orientation", "motion"):
            assert same_bits(ms[kind][rows].rows, want[kind]), (lo, kind)
    # and that is not what an unreset core would have given
    cont, _ = Core(CoreParams(), RATE).process(x[:600])
    assert not same_bits(cont[300:, MOT_OUT], out_a[:, MOT_OUT])
    assert rig.cores[0].snapshot() == ref.snapshot()


# --------------------------------------------------------------------------- 6. two devices
def test_two_devices_publish_on_their_own_topics_with_their_own_counters(ctx):
    r = Rig(ctx, names=("imu0", "imu1"))
    try:
        sub = r.subscriber()
        x0, x1 = samples(seed=3), samples(seed=4)[:500]
        r.push(0, x0[:200], 0)
        r.push(1, x1[:100], 0, seqs=range(1000, 1100))
        r.run0()
        r.push(1, x1[100:500], 100, seqs=range(1100, 1500))
        r.run0()
        r.push(0, x0[200:], 200)
        r.run0()
        msgs = recv_all(sub, 3 * 4)
        assert {m.topic for m in msgs} == {wire.topic(d, k).decode() for d in ("imu0", "imu1")
                                           for k in C.KINDS}
        for d, x, seq0, nb in (("imu0", x0, 0, 2), ("imu1", x1, 1000, 2)):
            out, _ = reference(x)
            want = expected_rows(x, out, seq0 + np.arange(len(x)))
            for kind, ms in by_kind(msgs, d).items():
                assert all(m.device == d for m in ms)
                assert [m.topic_seq for m in ms] == list(range(nb))
                assert same_bits(np.concatenate([m.rows for m in ms]), want[kind]), (d, kind)
        c0, c1 = r.counters
        assert (c0[C.C_SAMPLES], c0[C.C_BLOCKS], c0[C.C_NEXT_SEQ]) == (len(x0), 2, len(x0))
        assert (c1[C.C_SAMPLES], c1[C.C_BLOCKS], c1[C.C_NEXT_SEQ]) == (500, 2, 1500)
        assert c0[C.C_SEQ_GAPS] == c1[C.C_SEQ_GAPS] == 0
    finally:
        r.close()


# --------------------------------------------------------------------------- 7. slow subscriber
def test_a_stalled_subscriber_never_blocks_run(ctx):
    r = Rig(ctx, capacity=1024, sndhwm=30, sndbuf=4096)   # a pass (3 messages) fits
    try:
        stalled = r.subscriber(rcvhwm=1, rcvbuf=2048)      # never reads until the end
        x = np.tile(samples()[:500], (40, 1))              # 20000 samples, ~6.5 MB of rows
        x[:, 0] = np.arange(len(x)) / RATE
        durations = []
        for b in range(40):
            r.push(0, x[500 * b:500 * (b + 1)], 500 * b)
            t = time.monotonic()
            why = r.run0()
            durations.append(time.monotonic() - t)
            assert why & (C.R_ALERT | C.R_STATUS | C.R_SUBSCRIBE) == 0
        assert r.counters[0][C.C_SAMPLES] == len(x)
        assert r.consumer.sent == 120 and r.consumer.errors == 0   # dropped by ZeroMQ, not failed
        assert max(durations) < 2.0     # each pass returned (a blocked send would hang here)
        n = 0
        while stalled.recv(200) is not None:
            n += 1
        assert n < 120                  # the stalled one really was dropped to
        r.push(0, x[:10], len(x))       # one block after the stall: the gap shows
        r.run0()
        tail = [stalled.recv(2000) for _ in range(3)]
        assert [m.topic_seq for m in tail] == [40, 40, 40]
        assert n + 3 + stalled.lost == 123   # every message sent: received or counted lost
        stalled.close()
    finally:
        r.close()
