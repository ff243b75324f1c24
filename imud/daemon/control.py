"""The REP control socket (docs/protocol.md, "Control").

A request is one frame of UTF-8 JSON ``{"cmd": NAME, ...arguments}``; the
reply is one JSON object, ``{"ok": true, ...}`` or ``{"ok": false,
"error": "one line"}``. Every request gets exactly one reply, also a
malformed one: several frames, more than ``MAX_REQUEST`` bytes, JSON nested
deeper than ``MAX_DEPTH``, not an object. Only a frame beyond ``MAX_FRAME``
gets none: libzmq ends that peer's connection before it is read
(ZMQ_MAXMSGSIZE), so no peer can make the daemon hold more than
``RCVHWM`` such frames. If the socket fails all the same, the daemon stops
(exit 1, systemd restarts it) rather than run on with its control port
released for another process to take.

The socket lives in a thread of its own; commands (imud.daemon.commands)
run in the consumer thread between two blocks (the cores and the publisher
belong to it), so a command never races a block. The control thread hands a request over, wakes
the consumer and waits at most ``answer_timeout`` for the answer.
"""

from __future__ import annotations

import json
import logging
import queue
import threading

import zmq

from imud.native import name_os_thread
from imud.security import apply_server
from imud.settings import brief
from imud.wire import encode_json

log = logging.getLogger("imud.control")

MAX_REQUEST = 65536      # bytes of a request; larger ones get an error reply
MAX_FRAME = 1 << 20      # bytes of any frame: libzmq drops the connection of a peer sending more
MAX_DEPTH = 16           # nesting of the request's JSON
RCVHWM = 16              # frames queued per peer


class Pending:
    __slots__ = ("request", "reply", "done", "cancelled", "lock")

    def __init__(self, request: dict):
        self.request = request
        self.reply: dict | None = None
        self.done = threading.Event()
        self.cancelled = False
        self.lock = threading.Lock()


def error(text: str) -> dict:
    return {"ok": False, "error": text}


def parse_request(raw: bytes) -> dict:
    """The request object, or raise ValueError with what is wrong."""
    if len(raw) > MAX_REQUEST:
        raise ValueError(f"request of {len(raw)} bytes; at most {MAX_REQUEST}")
    try:
        req = json.loads(raw.decode())
    except RecursionError:
        raise ValueError(f"request is JSON nested deeper than {MAX_DEPTH} levels") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"request is not UTF-8 JSON: {str(exc)[:100]}") from None
    if not isinstance(req, dict) or not isinstance(req.get("cmd"), str):
        raise ValueError('request must be a JSON object with a string "cmd"')
    if _depth(req) > MAX_DEPTH:
        raise ValueError(f"request is JSON nested deeper than {MAX_DEPTH} levels")
    return req


def _depth(obj) -> int:
    """Nesting depth of a parsed JSON value, without recursion."""
    deepest, stack = 0, [(obj, 1)]
    while stack:
        o, d = stack.pop()
        if isinstance(o, (dict, list)):
            deepest = max(deepest, d)
            if deepest > MAX_DEPTH:
                return deepest
            stack.extend((c, d + 1) for c in (o.values() if isinstance(o, dict) else o))
    return deepest


class ControlServer:
    def __init__(self, ctx: zmq.Context, endpoint: str, wake, curve=None,
                 answer_timeout: float = 1.5, on_fail=None):
        self.sock = ctx.socket(zmq.REP)
        self.sock.linger = 0
        self.sock.setsockopt(zmq.MAXMSGSIZE, MAX_FRAME)
        self.sock.rcvhwm = RCVHWM
        if curve is not None:
            apply_server(self.sock, curve)
        self.sock.bind(endpoint)
        self.endpoint = self.sock.getsockopt_string(zmq.LAST_ENDPOINT)
        self.wake = wake
        self.answer_timeout = answer_timeout
        self.on_fail = on_fail      # called (control thread) if the socket fails for good
        self.requests = 0
        self._queue: queue.SimpleQueue[Pending] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="control", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.ident is None:   # never started (start-up failed later on)
            self.sock.close(0)
        else:
            self._thread.join(0.5)

    # ------------------------------------------------------ control thread
    def _run(self) -> None:
        name_os_thread("imud-control")
        try:
            while not self._stop.is_set():
                if not self.sock.poll(100, zmq.POLLIN):
                    continue
                frames = self._recv()
                try:
                    reply = encode_json(self._answer(frames))
                except Exception as exc:   # a bug must not leave the REP socket without its reply
                    log.exception("control request failed")
                    reply = encode_json(error(f"internal error: {exc!r}"[:200]))
                self.sock.send(reply)
        except Exception as exc:
            if not self._stop.is_set():
                log.critical("control socket failed: %r", exc)
                if self.on_fail is not None:
                    self.on_fail()
        finally:
            self.sock.close(0)

    def _recv(self) -> list[bytes]:
        """Every frame of the next request; frames past the first are only counted."""
        frames = [self.sock.recv()]
        self.requests += 1
        while self.sock.rcvmore:
            self.sock.recv()
            frames.append(b"")
        return frames

    def _answer(self, frames: list[bytes]) -> dict:
        if len(frames) != 1:
            return error(f"request has {len(frames)} frames; send one frame of JSON")
        try:
            req = parse_request(frames[0])
        except ValueError as exc:
            return error(str(exc))
        p = Pending(req)
        self._queue.put(p)
        self.wake.alert()   # the consumer leaves its jitted loop to answer
        if p.done.wait(self.answer_timeout):
            return p.reply
        with p.lock:
            if p.reply is not None:
                return p.reply
            p.cancelled = True
        return error(f"{brief(req['cmd'])}: daemon busy, no answer within {self.answer_timeout} s")

    # ----------------------------------------------------- consumer thread
    def serve_pending(self, handler) -> None:
        """Run every waiting request through ``handler(request) -> reply``."""
        while not self._queue.empty():   # (cheaper than an Empty exception every pass)
            try:
                p = self._queue.get_nowait()
            except queue.Empty:
                return
            with p.lock:
                if p.cancelled:
                    continue
                try:
                    reply = handler(p.request)
                except Exception as exc:  # a bug in one command must not kill the daemon
                    log.exception("control command %s failed", brief(p.request.get("cmd")))
                    reply = error(f"{brief(p.request.get('cmd'))}: internal error: {exc!r}"[:300])
                p.reply = reply
            p.done.set()
