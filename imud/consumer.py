"""The consumer's hot path, jitted and without the GIL: rings -> core -> ZeroMQ.

:func:`run` waits on the daemon's eventfd, takes every waiting sample of
each device as one block (imud.ring.ring_take), runs it through the core
(imud.core.kernel.core_step, the same call replay makes) and sends its raw,
orientation and motion rows to the PUB socket (imud.native.zmq_send, on
pyzmq's socket, in the same thread that uses it from Python). It returns
to Python only for what Python does: a deadline (heartbeat, status, the
watchdog), an alert (control request, device status, stop), a finished
motion segment, a sequence gap or overrun (status), a full history
(recording, gyro bias capture), a new subscription (last values) or the
first sample published. So a sample costs one thread wake and no Python.

:class:`Consumer` holds the arrays :func:`run` works on, in numba typed lists
(numba takes them as they are, no copies): per device its ring's arrays, its
counters (``C_*``), the motion segments not yet published and the history (raw
rows and state kept for Python when it asks); per device its core's arrays
(imud.core.pipeline.CoreArrays); per topic its name and the header of its last
message (what a late subscriber is sent again), and that message's rows.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.typed import List

from imud import schema as L
from imud import wire
from imud.core.kernel import core_step
from imud.core.params import CoreParams
from imud.core.pipeline import Core
from imud.devices.timebase import TimeBase
from imud.native import (
    ZMQ_DONTWAIT,
    ZMQ_EVENTS,
    ZMQ_POLLIN,
    ZMQ_SNDMORE,
    eventfd_wait,
    now_ns,
    sleep_until_ns,
    zmq_getsockopt,
    zmq_send,
)
from imud.ring import (HEAD, META_HOST_NS, META_SEQ, OVERRUNS, RAW_EXTRA0, RAW_IN0, RAW_SEQ,
                       TAIL, Ring, Wake, ring_take)

# why run() returned (bits)
R_DEADLINE, R_ALERT, R_SEGMENT, R_STATUS, R_HISTORY, R_SUBSCRIBE, R_FIRST = 0, 1, 2, 4, 8, 16, 32

# per device counters (Consumer.counters[d])
C_NEXT_SEQ = 0      # seq expected next (-1: none yet)
C_SAMPLES = 1       # samples taken
C_BLOCKS = 2        # blocks taken
C_SEQ_GAPS = 3      # samples missing between taken ones (device gaps and overruns)
C_OVERRUNS = 4      # ring overruns last seen
C_NSEG = 5          # rows in the segment buffer
C_SEG_LOST = 6      # segments that found the buffer full
C_HIST_ON = 7       # 1: keep history (recording, bias capture)
C_HIST_N = 8        # rows in the history
C_HIST_LOST = 9     # rows that found the history full
N_C = 10

# publisher counters (Consumer.pub)
P_SENT, P_ERRORS, P_FIRST_NS = 0, 1, 2

KINDS = (wire.RAW, wire.ORIENTATION, wire.MOTION)
# _send writes the header as 8 little-endian int64 words: magic+version+kind+flags,
# topic_seq, first_seq, n_rows | n_cols << 32, host_ns_first, host_ns_last, pub_ns,
# utc_offset_ns (kept up to date from Python: Consumer.set_utc_offset)
assert wire.HEADER.format == "<4sHBBQqIIqqqq", "wire.HEADER changed: update _send"
HEADER_BYTES = wire.HEADER.size
HEADER_WORDS = HEADER_BYTES // 8
ORI_IDX = np.array([L.OUT[c] for c in wire.COLUMNS[wire.ORIENTATION][1:]], np.int64)
MOTION_IDX = np.array([L.OUT[c] for c in wire.COLUMNS[wire.MOTION][1:]], np.int64)
O_STATE = L.OUT["state"]
SEG_CAP = 64
HISTORY_ROWS = 65536   # rows kept for Python: 6.5 s at 10 kHz before anything is lost


@njit(cache=True, nogil=True)
def _send(sock, topic, hdr, rows, first, ns0, ns1, pub, ts):
    """One message: topic, the 64-byte header (wire.HEADER, filled in place), the rows."""
    hdr[1] += 1                                       # topic_seq
    hdr[2] = first
    hdr[3] = rows.shape[0] | (np.int64(rows.shape[1]) << 32)   # n_rows, n_cols (intp may be 32-bit)
    hdr[4] = ns0
    hdr[5] = ns1
    hdr[6] = now_ns(ts)
    more = ZMQ_DONTWAIT | ZMQ_SNDMORE
    if (zmq_send(sock, topic.ctypes.data, topic.shape[0], more) < 0
            or zmq_send(sock, hdr.ctypes.data, HEADER_BYTES, more) < 0
            or zmq_send(sock, rows.ctypes.data, rows.size * 8, ZMQ_DONTWAIT) < 0):
        pub[P_ERRORS] += 1
    else:
        pub[P_SENT] += 1


@njit(cache=True, nogil=True)
def _rows_of(seq_col, out, idx):
    """[seq, out[:, idx]]: an orientation or motion message's rows."""
    n = out.shape[0]
    rows = np.empty((n, 1 + idx.shape[0]))
    for i in range(n):
        rows[i, 0] = seq_col[i]
        for j in range(idx.shape[0]):
            rows[i, 1 + j] = out[i, idx[j]]
    return rows


@njit(cache=True, nogil=True)
def _service(d, sock, devices, cores, topics, lasts, pub, ts):
    """Take, process and publish device ``d``'s waiting samples; returns R_* bits."""
    why = 0
    rows, metas, ctr, cnt, segbuf, hraw, hmeta, hstate = devices[d]
    if ctr[OVERRUNS] != cnt[C_OVERRUNS]:
        cnt[C_OVERRUNS] = ctr[OVERRUNS]
        why |= R_STATUS
    if ctr[HEAD] - ctr[TAIL] <= 0:
        return why
    raw, meta = ring_take(rows, metas, ctr, -1)
    n = raw.shape[0]
    first, last = meta[0, META_SEQ], meta[n - 1, META_SEQ]
    missing = last - first + 1 - n
    if cnt[C_NEXT_SEQ] >= 0 and first > cnt[C_NEXT_SEQ]:
        missing += first - cnt[C_NEXT_SEQ]
    if missing > 0:
        cnt[C_SEQ_GAPS] += missing
        why |= R_STATUS
    cnt[C_NEXT_SEQ] = last + 1
    cnt[C_SAMPLES] += n
    cnt[C_BLOCKS] += 1
    ns0, ns1 = meta[0, META_HOST_NS], meta[n - 1, META_HOST_NS]
    data = np.ascontiguousarray(raw[:, RAW_IN0:RAW_EXTRA0])
    params, coeffs, calib, state, wv, ws, zvb, vqf_params, vqf_coeffs, vqf_state = cores[d]
    out, segs = core_step(data, params, coeffs, calib, state, wv, ws, zvb, vqf_params, vqf_coeffs,
                          vqf_state)
    # raw, orientation and motion back to back: ZeroMQ's I/O thread wakes once for the three
    ori = _rows_of(raw[:, RAW_SEQ], out, ORI_IDX)
    mot = _rows_of(raw[:, RAW_SEQ], out, MOTION_IDX)
    t = 3 * d
    for k, rows_k in enumerate((raw, ori, mot)):
        topic, hdr = topics[t + k]
        _send(sock, topic, hdr, rows_k, first, ns0, ns1, pub, ts)
        lasts[t + k] = rows_k
    if pub[P_FIRST_NS] == 0:
        pub[P_FIRST_NS] = max(ns1, 1)
        why |= R_FIRST
    if segs.shape[0]:
        for s in range(segs.shape[0]):
            if cnt[C_NSEG] < segbuf.shape[0]:
                segbuf[cnt[C_NSEG]] = segs[s]
                cnt[C_NSEG] += 1
            else:
                cnt[C_SEG_LOST] += 1
        why |= R_SEGMENT
    if cnt[C_HIST_ON]:
        why |= _keep(cnt, hraw, hmeta, hstate, raw, meta, out)
    return why


@njit(cache=True, nogil=True)
def _keep(cnt, hraw, hmeta, hstate, raw, meta, out):
    """The block's raw rows, meta and state into the history Python takes (R_HISTORY when half full)."""
    n = raw.shape[0]
    for i in range(n):
        h = cnt[C_HIST_N]
        if h >= hraw.shape[0]:
            cnt[C_HIST_LOST] += n - i
            break
        hraw[h] = raw[i]
        hmeta[h] = meta[i]
        hstate[h] = out[i, O_STATE]
        cnt[C_HIST_N] = h + 1
    return R_HISTORY if 2 * cnt[C_HIST_N] >= hraw.shape[0] else 0


@njit(cache=True, nogil=True)
def run(wake_fd, flags, sock, until_ns, sub_every_ns, batch_ns, devices, cores, topics, lasts, pub):
    """Serve every device until ``until_ns`` (CLOCK_MONOTONIC) or something for Python: R_* bits.

    ``devices[d]`` are device d's ring arrays, counters, segment buffer and
    history, ``cores[d]`` its core's arrays (imud.core.pipeline.CoreArrays),
    ``topics[3 d + k]`` the topic and header of its raw, orientation and motion
    messages, ``lasts`` the rows each topic sent last. Looks for new
    subscriptions on the XPUB socket at most every ``sub_every_ns`` (each look
    is a syscall in ZeroMQ); with ``batch_ns`` > 0 a pass starts at most every
    ``batch_ns`` (fewer wakes, more latency).
    """
    ts = np.zeros(2, np.int64)
    scratch = np.zeros(1, np.int64)
    ev = np.zeros(2, np.int64)    # int value, size_t length for zmq_getsockopt
    next_sub = 0
    while True:
        start = now_ns(ts)
        why = 0
        for d in range(len(devices)):
            why |= _service(d, sock, devices, cores, topics, lasts, pub, ts)
        if flags[0] != 0:
            why |= R_ALERT
        if start >= next_sub:
            next_sub = start + sub_every_ns
            ev[0] = 0
            ev[1] = 4
            if zmq_getsockopt(sock, ZMQ_EVENTS, ev.ctypes.data, ev[1:].ctypes.data) == 0 \
                    and (ev[0] & ZMQ_POLLIN):
                why |= R_SUBSCRIBE
        if why:
            return why
        if batch_ns > 0:
            sleep_until_ns(min(start + batch_ns, until_ns), ts)
        now = now_ns(ts)
        if now >= until_ns:
            return R_DEADLINE
        eventfd_wait(wake_fd, (until_ns - now + 999_999) // 1_000_000, scratch)


def new_counters() -> np.ndarray:
    c = np.zeros(N_C, np.int64)
    c[C_NEXT_SEQ] = -1
    return c


@njit(cache=True)
def _list_of(arrays):
    out = List()
    for a in arrays:
        out.append(a)
    return out


@njit(cache=True)
def _item(arrays, i):
    return arrays[i]


def _typed(arrays) -> List:
    """A numba typed list of ``arrays`` (all of one type), built in compiled code: numba
    compiles the typed list's Python-side methods anew in every process, about 0.4 s
    per item type, where this is cached."""
    return _list_of(tuple(arrays))


class Consumer:
    """The arrays :func:`run` works on, for devices ``names`` with their ``rings``
    (imud.ring.Ring), ``cores`` (imud.core.pipeline.Core) and ``counters`` (int64 arrays
    made by :func:`new_counters`, shared with the caller); sending on the libzmq socket
    ``sock_handle`` (pyzmq's ``Socket.underlying``); the rows of device ``d`` carry
    wire.FLAG_T_HOST when ``t_host[d]``, the messages of the devices in ``simulated``
    wire.FLAG_SIMULATED. A core that replaced its arrays
    (``Core.generation``) is taken again before the next run."""

    def __init__(self, names, rings, cores, counters, wake, sock_handle: int, t_host=None,
                 simulated=()):
        self.wake = wake
        self.sock = int(sock_handle)
        self.cores = list(cores)
        n = len(self.cores)
        self.pub = np.zeros(4, np.int64)
        # Python reads these arrays through plain lists (a typed list's item from Python
        # is a jitted call, compiled on first use), the jitted loop through typed ones
        self.py = {
            "counters": list(counters),
            "segbufs": [np.zeros((SEG_CAP, L.N_SEG)) for _ in range(n)],
            "hraws": [np.zeros((HISTORY_ROWS, g.rows.shape[1])) for g in rings],
            "hmetas": [np.zeros((HISTORY_ROWS, 2), np.int64) for _ in range(n)],
            "hstates": [np.zeros(HISTORY_ROWS) for _ in range(n)],
            "hdrs": [self._header(k, (wire.FLAG_T_HOST if t_host and t_host[d] else 0)
                                  | (wire.FLAG_SIMULATED if name in simulated else 0))
                     for d, name in enumerate(names) for k in KINDS],
        }
        py = self.py
        self.devices = _typed((g.rows, g.meta, g.ctr, py["counters"][d], py["segbufs"][d],
                               py["hraws"][d], py["hmetas"][d], py["hstates"][d])
                              for d, g in enumerate(rings))
        self.topic_names = [wire.topic(name, k) for name in names for k in KINDS]
        self.topics = _typed((np.frombuffer(t, np.uint8).copy(), h)
                             for t, h in zip(self.topic_names, py["hdrs"]))
        self.lasts = _typed(np.zeros((0, 1)) for _ in range(3 * n))
        self._take_cores()

    @staticmethod
    def _header(kind: int, flags: int) -> np.ndarray:
        h = np.zeros(HEADER_WORDS, np.int64)
        h[0] = np.frombuffer(wire.encode_header(kind, flags, 0, 0, 0, 0, 0, 0, 0)[:8], "<i8")[0]
        h[1] = -1   # topic_seq of the last message sent: none yet
        return h

    def set_utc_offset(self, offset_ns: int) -> None:
        """The UTC offset (imud.daemon.clock) every header from now on carries."""
        for h in self.py["hdrs"]:
            h[HEADER_WORDS - 1] = offset_ns

    def _take_cores(self) -> None:
        self.generations = [c.generation for c in self.cores]
        self.core_arrays = _typed(tuple(c.arrays) for c in self.cores)

    def run(self, until_ns: int, sub_every_ns: int, batch_ns: int = 0) -> int:
        """:func:`run` until ``until_ns``. The wake's alert flag is cleared when it returns,
        before the caller looks at what is pending: an alert raised after that look is
        still set at the next call, which then returns at once."""
        if self.generations != [c.generation for c in self.cores]:
            self._take_cores()
        i64 = np.int64   # one signature whatever the values (imud.native)
        why = run(i64(self.wake.fd), self.wake.flags, i64(self.sock), i64(until_ns),
                  i64(sub_every_ns), i64(batch_ns), self.devices, self.core_arrays, self.topics,
                  self.lasts, self.pub)
        self.wake.flags[0] = 0
        return why

    # ------------------------------------------------------------ for Python
    sent = property(lambda self: int(self.pub[P_SENT]))       # messages sent
    errors = property(lambda self: int(self.pub[P_ERRORS]))   # sends that failed

    def take_segments(self, d: int) -> np.ndarray:
        cnt = self.py["counters"][d]
        segs = self.py["segbufs"][d][:cnt[C_NSEG]].copy()
        cnt[C_NSEG] = 0
        return segs

    def keep_history(self, d: int, on: bool) -> None:
        self.py["counters"][d][C_HIST_ON] = int(on)

    def take_history(self, d: int):
        """(raw rows, (host_ns, seq) rows, state) kept since the last take, copies."""
        py = self.py
        cnt = py["counters"][d]
        h = int(cnt[C_HIST_N])
        out = py["hraws"][d][:h].copy(), py["hmetas"][d][:h].copy(), py["hstates"][d][:h].copy()
        cnt[C_HIST_N] = 0
        return out

    @property
    def topics_sent(self) -> int:
        """Topics that have had a message from here."""
        return sum(1 for h in self.py["hdrs"] if h[1] >= 0)

    def last_topics(self) -> list:
        """The topics of :meth:`last_values`, without copying their messages."""
        return [t for t, h in zip(self.topic_names, self.py["hdrs"]) if h[1] >= 0]

    def last_values(self):
        """(topic, header, payload) of the last message of each topic sent from here."""
        for i, topic in enumerate(self.topic_names):
            h = self.py["hdrs"][i]
            if h[1] >= 0:
                yield topic, h.tobytes(), _item(self.lasts, i).tobytes()


def warm(n_devices: int = 1) -> None:
    """Compile (or load from numba's cache) the producer's and the consumer's jitted code
    now, on throw-away devices (as many as the daemon will have: the typed lists are
    built from tuples, one specialisation per length): compiling holds the GIL for
    seconds, which a running driver must not wait through."""
    TimeBase(0.01).map(0.0, 0)
    wake = Wake()
    try:
        rings = [Ring(2, wake=wake) for _ in range(n_devices)]
        for ring in rings:
            ring.push(np.zeros(L.N_IN), 0)
        c = Consumer([f"warm{i}" for i in range(n_devices)], rings,
                     [Core(CoreParams(), 100.0) for _ in rings],
                     [new_counters() for _ in rings], wake, 0)
        c.run(0, 0)
        list(c.last_values())
    finally:
        wake.close()
