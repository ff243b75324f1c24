"""The data socket's front door: the network talks ZMTP to this gate, the gate to the XPUB.

libzmq's XPUB (PUB and XPUB_MANUAL alike) puts every prefix a peer subscribes
to into a trie, in the thread that sends the rows, and keeps it until that
peer leaves; no socket option bounds it. 100 000 distinct 100-byte prefixes
from one peer took 470 MB and held the rows up 1.4 s (tools/fuzz_data.py).
So without CURVE on the data socket (where any peer may connect) the XPUB
listens on a private ``ipc://`` path (a 0700 directory) and this gate listens
on the configured ``tcp://`` endpoint: one thread that accepts each peer, opens
a connection to the XPUB for it, and passes the bytes through. The daemon's
bytes go to the peer untouched; the peer's are read as ZMTP 3.0/3.1 frames
(rfc.zeromq.org 23 and 37) and only what a subscriber needs gets through:

- the greeting (NULL mechanism), READY, PING/PONG and ERROR commands;
- subscriptions and cancels (3.0 messages ``\\x01prefix``/``\\x00prefix``,
  3.1 commands SUBSCRIBE/CANCEL), and of those only a prefix some topic of
  the daemon starts with (``prefixes``), a repeat of one at most once per
  ``REPEAT_GAP_S`` per connection (it asks for the last values again), and a
  cancel only of what that connection subscribed;
- anything else (a data message, a frame over ``MAX_FRAME`` bytes, another
  mechanism, ZMTP before 3.0) closes that peer's connection.

So libzmq's trie holds at most the topics' prefixes per peer. Frames are
read from token buckets: ``FRAMES_PER_S`` a second per peer and
``ALL_FRAMES_PER_S`` for all peers together (100 flooding peers at once took
67 % of a CPU and held rows up 110 ms with the per-peer bucket alone); a peer
that sends faster is simply not read until the tokens refill (then it is read
again with the others, in turn), and TCP flow control makes it wait: any
number of floods cost the gate a bounded share of a CPU and no memory. A
slow peer: at most ``OUT_LIMIT`` bytes wait here for it, then the gate stops
reading its XPUB connection and the XPUB drops messages to that peer alone
at its high-water mark, as it would without the gate. Connections: at most
``MAX_PEERS``, and ``MAX_PEERS_PER_HOST`` from one remote address (this
host's own processes may use the rest); more are closed at once.

The rows' path, XPUB connection to peer, runs in :func:`pump` (jitted, no
GIL) while nothing waits for that peer ("fast"); the thread's Python loop
sees only the peers' frames, new connections, closes and slow peers.
"""

from __future__ import annotations

import errno
import fcntl
import ipaddress
import logging
import os
import socket
import struct
import tempfile
import threading
import time

import numpy as np
from numba import njit

from imud.native import name_os_thread, now_ns, poll, read, write
from imud.ring import Wake
from imud.security import LogLimiter, is_loopback_host

log = logging.getLogger("imud.gate")

MAX_FRAME = 1024          # bytes of a frame's body a peer may send (a READY with metadata ~100),
                          # here and at the XPUB (imud.publisher: ZMQ_MAXMSGSIZE; CURVE's handshake ~300-600)
FRAMES_PER_S = 1000       # frames read per second and peer (a client subscribes a few times)
ALL_FRAMES_PER_S = 10000  # frames read per second from all peers (~3 % of a CPU)
RESUME_FRAMES = 100       # a throttled peer is read again once this many frames are due (10 wakes/s)
REPEAT_GAP_S = 0.1        # s between two passes of one prefix on one connection
OUT_LIMIT = 1 << 20       # bytes waiting for one peer before its XPUB connection is not read
MAX_PEERS = 128           # 3 descriptors each (the gate's two, the XPUB's one)
MAX_PEERS_PER_HOST = 32
STOP_WAIT_S = 2.0         # close() waits this long for the thread
_CHUNK = 1 << 16
_GREETING = 64
_SIGNATURE = 10
_SIOCGIFADDR = 0x8915
_IN, _OUT, _ERR, _HUP = 1, 4, 8, 16   # poll(2)'s POLLIN, POLLOUT, POLLERR, POLLHUP
_READABLE = _IN | _ERR | _HUP         # recv tells which
_EVENTS_KEEP = (1 << 48) - 1          # a struct pollfd word without its revents

_CMD_PASS = {b"READY", b"PING", b"PONG", b"ERROR"}
# accept(2): errors of the pending connection (it is gone, the next may be fine)
_ACCEPT_GONE = {errno.ECONNABORTED, errno.EPROTO, errno.ENETDOWN, errno.EHOSTUNREACH,
                errno.ENETUNREACH, errno.ENOPROTOOPT, errno.EHOSTDOWN, errno.ENONET,
                errno.EOPNOTSUPP, errno.ETIMEDOUT, errno.EPERM}


class Refused(Exception):
    """The peer sent what a subscriber does not: its connection is closed."""


def bind_address(host: str) -> tuple[int, str]:
    """(address family, address) a tcp:// endpoint's host binds to: ``*``, an IPv4 or
    IPv6 address, a host name, or an interface name (its IPv4 address, as libzmq)."""
    if host == "*":
        return socket.AF_INET, "0.0.0.0"
    try:
        ip = ipaddress.ip_address(host)
        return (socket.AF_INET6 if ip.version == 6 else socket.AF_INET), str(ip)
    except ValueError:
        pass
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            got = fcntl.ioctl(s.fileno(), _SIOCGIFADDR, struct.pack("256s", host.encode()[:15]))
        return socket.AF_INET, socket.inet_ntoa(got[20:24])
    except OSError:
        pass
    try:      # IPv4 first, as libzmq without ZMQ_IPV6 (its clients would not find an IPv6 bind)
        info = socket.getaddrinfo(host, None, socket.AF_INET, socket.SOCK_STREAM)
    except socket.gaierror:
        info = socket.getaddrinfo(host, None, socket.AF_UNSPEC, socket.SOCK_STREAM)
    family, *_, addr = info[0]
    return family, addr[0]


class _Bucket:
    """A token bucket: ``rate`` tokens a second, at most ``burst`` saved."""

    __slots__ = ("rate", "burst", "tokens", "t")

    def __init__(self, rate: float, burst: float, now: float):
        self.rate, self.burst, self.tokens, self.t = float(rate), float(burst), float(burst), now

    def refill(self, now: float) -> float:
        self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
        self.t = now
        return self.tokens

    def wait(self, now: float, need: float) -> float:
        """Seconds until ``need`` tokens are saved."""
        return (need - self.tokens) / self.rate - (now - self.t)


@njit(cache=True, nogil=True)
def pump(pfd, to, buf, res, deadline_ns, ts):
    """The gate's hot path, without the GIL (imud.native's libc calls).

    ``pfd``: one struct pollfd per slot as an int64 word (fd | events << 32,
    revents in the top 16 bits). Polls them; a readable XPUB connection in
    fast mode (``to[k]``: its peer's fd, else -1) is read into ``buf`` and
    written on to the peer, and the poll goes on. Returns to Python the slot k
    of anything else: res = (0, revents) for an event, (1, read, written) when
    the peer did not take all that was read; -1 at ``deadline_ns``
    (CLOCK_MONOTONIC, time.monotonic_ns's; < 0: none) however busy the rows
    keep it, or when the poll was interrupted. ``ts``: int64[2] scratch. A
    Python thread's wake per row message cost the daemon 3 % of a CPU at 350
    samples/s; this way a row passes without the GIL.
    """
    n = pfd.shape[0]
    while True:
        for k in range(n):
            pfd[k] &= _EVENTS_KEEP
        wait_ms = -1
        if deadline_ns >= 0:
            left = deadline_ns - now_ns(ts)
            if left <= 0:
                return -1
            wait_ms = (left + 999_999) // 1_000_000
        if poll(pfd.ctypes.data, n, wait_ms) <= 0:
            return -1
        for k in range(n):
            rev = (pfd[k] >> 48) & 0xFFFF
            if rev == 0:
                continue
            got = 0
            if to[k] >= 0 and rev == _IN:
                got = read(pfd[k] & 0xFFFFFFFF, buf.ctypes.data, buf.shape[0])
            if got <= 0:
                res[0], res[1] = 0, rev
                return k
            sent = write(to[k], buf.ctypes.data, got)
            if sent != got:
                res[0], res[1], res[2] = 1, got, max(sent, 0)
                return k


class _Peer:
    __slots__ = ("sock", "inner", "host", "inbuf", "to_inner", "to_peer", "sent", "greeted_n", "from_inner",
                 "bucket", "throttled", "subs", "mask_peer", "mask_inner", "fast")

    def __init__(self, sock, inner, host, now):
        self.sock, self.inner, self.host = sock, inner, host
        self.inbuf = bytearray()       # the peer's bytes not parsed yet
        self.to_inner = bytearray()    # parsed frames that pass, for the XPUB
        self.to_peer = bytearray()     # the XPUB's bytes for the peer, from ``sent`` on
        self.sent = 0
        self.greeted_n = 0                        # the greeting's bytes passed so far (_GREETING: done)
        self.from_inner = 0                       # bytes the XPUB sent (counted to its greeting)
        self.bucket = _Bucket(FRAMES_PER_S, 2 * RESUME_FRAMES, now)
        self.throttled = False                    # out of tokens: not read until RESUME_FRAMES
        self.subs: dict[bytes, float] = {}   # prefix -> when it last passed
        self.mask_peer = self.mask_inner = 0     # poll events wanted on each socket
        self.fast = False                        # the pump passes the XPUB's bytes on itself


class Gate:
    """Listens on ``host``:``port`` and serves each peer through the XPUB at ``ipc_path``.

    ``prefixes``: every prefix of every topic; no other passes.
    Counters (``counters()``): peers now, accepted, refused (connections closed
    for what the peer sent or for the limits), subscriptions passed and dropped,
    throttled (times a peer had to wait for its tokens).
    """

    def __init__(self, host: str, port: int, ipc_path: str, prefixes: set[bytes]):
        family, addr = bind_address(host)
        self.listener = socket.socket(family, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.listener.bind((addr, port))
        except OSError:
            self.listener.close()
            raise
        self.listener.listen(128)
        self.listener.setblocking(False)
        bound = self.listener.getsockname()
        self.endpoint = f"tcp://[{bound[0]}]:{bound[1]}" if family == socket.AF_INET6 \
            else f"tcp://{bound[0]}:{bound[1]}"
        self.ipc_path = ipc_path
        self.prefixes = prefixes
        self.peers: dict[socket.socket, _Peer] = {}
        self.per_host: dict[str, int] = {}
        self.stats = dict(accepted=0, refused=0, passed=0, dropped=0, throttled=0)
        self._wake = Wake()         # close() ends the pump's poll with it
        self._stop = False
        self._listen_again = None   # when accepting resumes after a failed accept
        self._throttled: set[_Peer] = set()
        self.budget = _Bucket(ALL_FRAMES_PER_S, 20 * RESUME_FRAMES, time.monotonic())   # all peers
        self._turn = 0
        self._current = None        # the peer being served (an unexpected error closes it)
        self._said = LogLimiter()   # a peer reconnecting in a loop: a line a minute, not a flood
        # the pump's slots, rebuilt when a socket's wanted events change
        self._slots: list = []
        self._pfd = np.zeros(0, np.int64)
        self._to = np.zeros(0, np.int64)
        self._dirty = True
        self._buf = np.empty(_CHUNK, np.uint8)
        self._res = np.zeros(3, np.int64)
        self._ts = np.zeros(2, np.int64)
        self.thread = threading.Thread(target=self._run, name="imud-gate", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def close(self) -> None:
        self._stop = True
        try:
            self._wake.set()
        except OSError:
            pass
        if self.thread.is_alive():
            self.thread.join(STOP_WAIT_S)
            if self.thread.is_alive():   # its sockets are still in use: closing them under it
                log.warning("data socket gate: its thread did not stop within %g s; its "
                            "connections are left to the end of the process", STOP_WAIT_S)
                return
        for p in list(self.peers.values()):
            self._drop(p)
        self.listener.close()
        self._wake.close()

    def counters(self) -> dict:
        return dict(peers=len(self.peers), **self.stats)

    def _say(self, key, level: int, msg: str, *args, exc_info: bool = False) -> None:
        """Log ``msg`` unless a line of ``key`` went out within REPEAT_LOG_S (imud.security:
        a peer reconnecting in a loop must not flood the journal); the next line says how
        many it stood for."""
        quiet = self._said.due(key)
        if quiet is not None:
            log.log(level, msg + "%s", *args, f" ({quiet} more since the last such line)" if quiet else "",
                    exc_info=exc_info)

    # ------------------------------------------------------------------ loop
    def _run(self) -> None:
        name_os_thread("imud-gate")
        while not self._stop:
            try:
                self._once()
            except Exception:   # a fault of ours must not end the data socket: its peer goes
                peer = self._current
                self._say(("fault", peer.host if peer is not None else None), logging.ERROR,
                          "data socket gate: unexpected error; closing that connection", exc_info=True)
                if peer is not None:
                    self._drop(peer)
                self._dirty = True

    def _once(self) -> None:
        """One poll and what it found; the throttled peers whose turn has come."""
        self._current = None
        if self._dirty:
            self._rebuild()
        timeout = self._throttle_wait()
        # np.int64: one signature on 32-bit machines too, where numba types a small int as int32
        deadline = np.int64(-1 if timeout is None else time.monotonic_ns() + int(timeout * 1e9))
        k = pump(self._pfd, self._to, self._buf, self._res, deadline, self._ts)
        if k >= 0:
            what = self._slots[k]
            self._current = what[0] if isinstance(what, tuple) else None
            if self._res[0] == 1:            # read, but the peer took only part
                peer = what[0]
                peer.to_peer += self._buf[self._res[2]:self._res[1]].tobytes()
                self._step(peer)
            elif what == "listener":
                self._accept()
            elif what == "wake":
                self._wake.clear()
            elif what[0].sock in self.peers:
                self._serve(what[0], what[1], int(self._res[1]))
        now = time.monotonic()
        if self._listen_again is not None and now >= self._listen_again:
            self._listen_again = None
            self._dirty = True
        if self._throttled and self.budget.refill(now) >= RESUME_FRAMES:
            due = [p for p in self._throttled if p.bucket.refill(now) >= RESUME_FRAMES]
            self._turn += 1                  # each in turn first: a swarm starves nobody
            k = self._turn % max(1, len(due))
            for peer in due[k:] + due[:k]:
                if self.budget.tokens < 1.0:
                    break                    # the others wait for the next round untouched
                self._throttled.discard(peer)
                peer.throttled = False
                self._current = peer
                self._step(peer)

    def _rebuild(self) -> None:
        """The pump's slots: the listener (unless paused), the wake socket, and each
        peer's sockets that wait for something."""
        slots, words, to = [], [], []

        def add(what, fd, events, dest=-1):
            slots.append(what)
            words.append((fd & 0xFFFFFFFF) | (events << 32))
            to.append(dest)

        if self._listen_again is None:
            add("listener", self.listener.fileno(), _IN)
        add("wake", self._wake.fd, _IN)
        for peer in self.peers.values():
            if peer.mask_peer:
                add((peer, "peer"), peer.sock.fileno(), peer.mask_peer)
            if peer.mask_inner:
                add((peer, "inner"), peer.inner.fileno(), peer.mask_inner,
                    peer.sock.fileno() if peer.fast else -1)
        self._slots = slots
        self._pfd = np.array(words, np.int64)
        self._to = np.array(to, np.int64)
        self._dirty = False

    def _throttle_wait(self) -> float | None:
        """Time until a throttled peer may be read again or accepting resumes (None: never)."""
        if not self._throttled and self._listen_again is None:
            return None
        now = time.monotonic()
        waits = []
        if self._throttled:
            w = self.budget.wait(now, RESUME_FRAMES)
            # the budget for all binds first in a swarm: then no peer needs asking
            waits.append(w if w > 0.0 else min(p.bucket.wait(now, RESUME_FRAMES) for p in self._throttled))
        if self._listen_again is not None:
            waits.append(self._listen_again - now)
        return max(0.001, min(waits))

    def _accept(self) -> None:
        while True:
            try:
                sock, addr = self.listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                if exc.errno in _ACCEPT_GONE:
                    continue   # that connection's own trouble: on to the next
                # EMFILE, ENFILE, ENOBUFS, ENOMEM (or what never happens on a listener of
                # ours, EBADF, EINVAL): no accepting for a second, rather than a busy loop
                log.warning("data socket: accept failed, pausing 1 s: %s", exc)
                self._listen_again = time.monotonic() + 1.0
                self._dirty = True
                return
            host = addr[0]
            if len(self.peers) >= MAX_PEERS or (self.per_host.get(host, 0) >= MAX_PEERS_PER_HOST
                                                and not is_loopback_host(host)):
                self.stats["refused"] += 1
                sock.close()
                continue
            try:
                inner = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
                inner.connect(self.ipc_path)
            except OSError as exc:
                self._say(("publisher", None), logging.WARNING,
                          "data socket: no connection to the publisher: %s", exc)
                inner.close()
                sock.close()
                continue
            for s in (sock, inner):
                s.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            peer = _Peer(sock, inner, host, time.monotonic())
            self.peers[sock] = peer
            self.per_host[host] = self.per_host.get(host, 0) + 1
            self.stats["accepted"] += 1
            self._arm(peer)

    # ------------------------------------------------------------- one peer
    def _serve(self, peer: _Peer, side: str, mask: int) -> None:
        if mask & _READABLE:
            # at most _CHUNK of the peer's bytes wait here unparsed (docs/protocol.md, "Limits");
            # with none to spare it was not asked for more (_arm): a hang-up or an error came
            room = _CHUNK if side == "inner" else _CHUNK - len(peer.inbuf)
            try:
                data = (peer.inner if side == "inner" else peer.sock).recv(room) if room > 0 else b""
            except (BlockingIOError, InterruptedError):
                data = None
            except OSError:
                data = b""
            if data == b"":                      # closed, by the peer or by the XPUB
                self._drop(peer)
                return
            if data and side == "inner":
                peer.to_peer += data
                peer.from_inner = min(_GREETING, peer.from_inner + len(data))
            elif data:
                peer.inbuf += data
        self._step(peer)

    def _step(self, peer: _Peer) -> None:
        """Parse what waits, send what can go, and set what to wait for."""
        try:
            self._parse(peer)
            self._flush_inner(peer)
            self._flush_peer(peer)
        except Refused as exc:
            self.stats["refused"] += 1
            self._say(("refused", peer.host), logging.INFO,
                      "data socket: closed the connection of %s: %s", peer.host, exc)
            self._drop(peer)
            return
        except OSError:
            self._drop(peer)
            return
        self._arm(peer)

    def _flush_peer(self, peer: _Peer) -> None:
        if peer.sent < len(peer.to_peer):
            try:
                peer.sent += peer.sock.send(memoryview(peer.to_peer)[peer.sent:])
            except (BlockingIOError, InterruptedError):
                pass
            if peer.sent == len(peer.to_peer):
                peer.to_peer.clear()
                peer.sent = 0
            elif peer.sent > OUT_LIMIT // 2:
                del peer.to_peer[:peer.sent]
                peer.sent = 0

    def _flush_inner(self, peer: _Peer) -> None:
        if peer.to_inner:
            try:
                n = peer.inner.send(peer.to_inner)
            except (BlockingIOError, InterruptedError):
                return
            del peer.to_inner[:n]

    def _arm(self, peer: _Peer) -> None:
        want_peer = _OUT if peer.sent < len(peer.to_peer) else 0
        if not peer.throttled and len(peer.inbuf) < _CHUNK and len(peer.to_inner) < _CHUNK:
            want_peer |= _IN
        want_inner = _OUT if peer.to_inner else 0
        if len(peer.to_peer) - peer.sent < OUT_LIMIT:
            want_inner |= _IN
        fast = want_inner == _IN and not want_peer & _OUT and peer.from_inner >= _GREETING
        if (want_peer, want_inner, fast) != (peer.mask_peer, peer.mask_inner, peer.fast):
            peer.mask_peer, peer.mask_inner, peer.fast = want_peer, want_inner, fast
            self._dirty = True

    def _drop(self, peer: _Peer) -> None:
        if self.peers.pop(peer.sock, None) is None:
            return
        self._throttled.discard(peer)
        self._dirty = True
        for sock in (peer.sock, peer.inner):
            sock.close()
        n = self.per_host.get(peer.host, 1) - 1
        if n > 0:
            self.per_host[peer.host] = n
        else:
            self.per_host.pop(peer.host, None)

    # -------------------------------------------------------------- parsing
    def _parse(self, peer: _Peer) -> None:
        buf = peer.inbuf
        if peer.greeted_n < _GREETING:
            # libzmq's pace (it closes a connection that sends it all at once): the
            # signature, the rest once the XPUB's signature and version are back, the
            # frames once its whole greeting is; checked as far as it has come
            g = bytes(buf[:_GREETING])
            if (g[:1] and g[0] != 0xFF) or (len(g) > 9 and g[9] != 0x7F) \
                    or (len(g) > 10 and g[10] < 3):
                raise Refused("not a ZMTP 3 greeting")
            if len(g) >= 32 and g[12:32].rstrip(b"\0") != b"NULL":
                raise Refused("mechanism is not NULL")
            upto = min(len(g), _SIGNATURE if peer.from_inner <= _SIGNATURE else _GREETING)
            peer.to_inner += g[peer.greeted_n:upto]
            peer.greeted_n = max(peer.greeted_n, upto)
            if peer.greeted_n < _GREETING:
                return
            del buf[:_GREETING]
        if peer.from_inner < _GREETING or peer.throttled:
            return   # a throttled peer's frames wait for its turn (_once), counted once
        pos, now = 0, time.monotonic()
        mine, all_ = peer.bucket, self.budget
        mine.refill(now)
        all_.refill(now)
        while len(buf) - pos >= 2 and len(peer.to_inner) < _CHUNK:
            if mine.tokens < 1.0 or all_.tokens < 1.0:
                peer.throttled = True
                self._throttled.add(peer)
                self.stats["throttled"] += 1
                break
            flags = buf[pos]
            if flags & 0xF8:
                raise Refused("reserved frame flags")
            head = 9 if flags & 0x02 else 2
            if len(buf) - pos < head:
                break
            size = int.from_bytes(buf[pos + 1:pos + head], "big")
            if size > MAX_FRAME:
                raise Refused(f"a frame of {size} bytes (at most {MAX_FRAME})")
            end = pos + head + size
            if len(buf) < end:
                break
            self._frame(peer, flags, bytes(buf[pos + head:end]), buf[pos:end], now)
            mine.tokens -= 1.0
            all_.tokens -= 1.0
            pos = end
        del buf[:pos]

    def _frame(self, peer: _Peer, flags: int, body: bytes, raw, now: float) -> None:
        if flags & 0x04:                              # a command
            if flags & 0x01 or not body:
                raise Refused("a malformed command")
            name = body[1:1 + body[0]]
            if name in _CMD_PASS:
                peer.to_inner += raw
            elif name in (b"SUBSCRIBE", b"CANCEL"):
                self._subscription(peer, name == b"SUBSCRIBE", body[1 + body[0]:], raw, now)
            else:
                raise Refused(f"command {name[:20]!r}")
        elif flags & 0x01 or not body or body[0] > 1:
            raise Refused("a data message (a subscriber sends subscriptions only)")
        else:
            self._subscription(peer, body[0] == 1, body[1:], raw, now)

    def _subscription(self, peer: _Peer, subscribe: bool, prefix: bytes, raw, now: float) -> None:
        if prefix not in self.prefixes:
            self.stats["dropped"] += 1           # matches nothing this daemon sends
            return
        if subscribe:
            last = peer.subs.get(prefix)
            if last is not None and now - last < REPEAT_GAP_S:
                self.stats["dropped"] += 1
                return
            peer.subs[prefix] = now
        elif peer.subs.pop(prefix, None) is None:
            self.stats["dropped"] += 1
            return
        self.stats["passed"] += 1
        peer.to_inner += raw


def private_ipc_path() -> tuple[str, str]:
    """(directory, path) for the XPUB's ipc:// socket: a new 0700 directory, so only
    this user reaches the XPUB behind the gate."""
    base = (os.environ.get("RUNTIME_DIRECTORY") or os.environ.get("XDG_RUNTIME_DIR") or "").split(":")[0] or None
    try:
        d = tempfile.mkdtemp(prefix="imud-pub-", dir=base)
    except OSError as exc:
        if base is None or exc.errno not in (errno.EACCES, errno.ENOENT, errno.EROFS):
            raise
        d = tempfile.mkdtemp(prefix="imud-pub-")
    return d, os.path.join(d, "xpub")
