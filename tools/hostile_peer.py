"""One hostile peer of the data socket, for tools/fuzz_data.py (a process of its own).

    python tools/hostile_peer.py MODE tcp://HOST:PORT N SECONDS

Prints how many messages or connections it sent. MODE: flood (SUBSCRIBE ""
as fast as it can), large (1 MiB subscriptions, one connection each),
distinct (different 100-byte prefixes; flood and distinct stay connected for
SECONDS, so what the daemon has not read yet keeps pressing), swarm (N
connections at once, each flooding for SECONDS), garbage (random bytes, a greeting
then random bytes, a frame header claiming 2**60 bytes), churn (subscribers
that connect, subscribe and leave).
"""

import random
import socket
import sys
import time

import zmq

GREETING = b"\xff" + bytes(8) + b"\x7f\x03\x00NULL" + bytes(16) + b"\x00" + bytes(31)   # ZMTP 3.0
READY = b"\x04\x19\x05READY\x0bSocket-Type\x00\x00\x00\x03SUB"


def zmtp_sub(host: str, port: str) -> socket.socket:
    """A SUB spoken by hand: an XSUB would put a 1 MiB prefix into its own trie first
    (and libzmq's trie recurses per byte: it crashes)."""
    c = socket.create_connection((host, int(port)))
    c.sendall(GREETING + READY)
    c.settimeout(2.0)
    try:
        c.recv(64)
    except OSError:
        pass
    return c


def main() -> None:
    mode, endpoint, n, seconds = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
    host, port = endpoint[len("tcp://"):].rsplit(":", 1)
    ctx = zmq.Context()
    sent = 0
    end = time.monotonic() + seconds
    rnd = random.Random(2)
    if mode == "flood":
        s = ctx.socket(zmq.XSUB)
        s.sndhwm = 0
        s.connect(endpoint)
        while sent < n and time.monotonic() < end:
            for _ in range(1000):
                s.send(b"\x01")
            sent += 1000
    elif mode == "large":
        for i in range(n):
            c = zmtp_sub(host, port)
            body = b"\x01" + bytes([65 + i % 26]) * (1 << 20)
            try:
                c.sendall(b"\x02" + len(body).to_bytes(8, "big") + body)
            except OSError:
                pass   # the daemon closed the connection when it saw the size
            c.close()
            sent += 1
    elif mode == "distinct":
        s = ctx.socket(zmq.XSUB)
        s.sndhwm = 0
        s.connect(endpoint)
        while sent < n and time.monotonic() < end:
            s.send(b"\x01imud/" + rnd.randbytes(95))
            sent += 1
    elif mode == "swarm":
        # many peers at once: n connections, each flooding subscriptions (the gate reads each
        # at its frame rate, so together they are n times one)
        socks = []
        for _ in range(n):
            x = ctx.socket(zmq.XSUB)
            x.sndhwm = 0
            x.connect(endpoint)
            socks.append(x)
        while time.monotonic() < end:
            for x in socks:
                for _ in range(100):
                    x.send(b"\x01imud/" + rnd.randbytes(10) if sent % 2 else b"\x01")
                    sent += 1
            time.sleep(0.01)
    elif mode == "garbage":
        for i in range(n):
            c = socket.create_connection((host, int(port)))
            kind = i % 3
            try:
                if kind == 0:
                    c.sendall(rnd.randbytes(rnd.randrange(1, 4000)))
                elif kind == 1:
                    c.sendall(GREETING + rnd.randbytes(rnd.randrange(1, 2000)))
                else:
                    c.sendall(GREETING + READY + b"\x02" + (1 << 60).to_bytes(8, "big") + b"x" * 100)
            except OSError:
                pass
            c.close()
            sent += 1
    elif mode == "churn":
        for i in range(n):
            s = ctx.socket(zmq.SUB)
            s.linger = 0
            s.subscribe(b"imud/")
            s.connect(endpoint)
            s.poll(20)
            s.close(0)
            sent += 1
    if mode in ("flood", "distinct", "swarm"):
        # stay connected for the whole phase: what the daemon has not read yet keeps
        # pressing on it (leaving at once would drop the peer's queue with the peer)
        time.sleep(max(0.0, end - time.monotonic()))
    print(sent, flush=True)


if __name__ == "__main__":
    main()
