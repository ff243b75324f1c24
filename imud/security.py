"""ZeroMQ CURVE keys for imud's sockets (pyzmq's zmq.auth).

Layout of a keys directory made by ``imud keys DIR``::

    DIR/server.key          server public key   (give to clients)
    DIR/server.key_secret   server key pair     (stays on the Pi)
    DIR/client.key          client public key
    DIR/client.key_secret   client key pair     (copy to the laptop)
    DIR/authorized/         public keys of the clients the server accepts

A client needs the server's public key and its own key pair, i.e. a
directory holding ``server.key`` and ``<name>.key_secret``.
"""

from __future__ import annotations

import ipaddress
import logging
import math
import os
import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import zmq.auth
from zmq.auth.thread import ThreadAuthenticator
from zmq.utils import z85

from imud.errors import ConfigError, ImudError, UsageError


@dataclass
class ServerCurve:
    public: bytes
    secret: bytes
    authorized_dir: str


@dataclass
class ClientCurve:
    server_public: bytes
    public: bytes
    secret: bytes


def create_keys(directory: str | Path, client: str = "client") -> dict[str, Path]:
    """Create the server key pair (unless present) and a client key pair, authorized."""
    d = Path(directory)
    auth = d / "authorized"
    try:
        d.mkdir(parents=True, exist_ok=True)
        auth.mkdir(exist_ok=True)
        if not (d / "server.key_secret").exists():
            zmq.auth.create_certificates(d, "server")
        if (d / f"{client}.key_secret").exists():
            raise UsageError(f"{d / (client + '.key_secret')} exists already; pick another --client name")
        pub, secret = zmq.auth.create_certificates(d, client)
        shutil.copy(pub, auth / f"{client}.key")
        for p in d.glob("*.key_secret"):
            os.chmod(p, 0o600)
    except OSError as exc:
        raise ImudError(f"cannot write keys to {d}: {exc.strerror}") from None
    return {"server_public": d / "server.key", "server_secret": d / "server.key_secret",
            "client_public": Path(pub), "client_secret": Path(secret), "authorized": auth}


def _load(path: Path, want_secret: bool, what: str) -> tuple[bytes, bytes | None]:
    try:
        public, secret = zmq.auth.load_certificate(path)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{what}: cannot load CURVE key {path}: {exc}") from None
    if want_secret and not secret:
        raise ConfigError(f"{what}: {path} holds no secret key (use the .key_secret file)")
    return public, secret


def load_server(secret_file: str, authorized_dir: str, what: str = "daemon") -> ServerCurve:
    p = Path(secret_file)
    public, secret = _load(p, True, f"{what}.curve_server_key")
    if not authorized_dir or not Path(authorized_dir).is_dir():
        raise ConfigError(f"{what}.curve_authorized_dir: {authorized_dir!r} is not a directory "
                          "of client public keys")
    return ServerCurve(public, secret, str(authorized_dir))


def load_client(spec) -> ClientCurve:
    """A ClientCurve from a ClientCurve, or a keys directory (server.key + one *.key_secret)."""
    if spec is None or isinstance(spec, ClientCurve):
        return spec
    d = Path(spec)
    if not d.is_dir():
        raise UsageError(f"CURVE keys: {d} is not a directory with server.key and a client .key_secret")
    server_public, _ = _load(d / "server.key", False, "CURVE keys")
    secrets = sorted(p for p in d.glob("*.key_secret") if p.name != "server.key_secret")
    if not secrets:
        raise UsageError(f"CURVE keys: no client .key_secret in {d}")
    public, secret = _load(secrets[0], True, "CURVE keys")
    return ClientCurve(server_public, public, secret)


def apply_server(sock, curve: ServerCurve) -> None:
    sock.curve_server = True
    sock.curve_publickey = curve.public
    sock.curve_secretkey = curve.secret


def apply_client(sock, curve: ClientCurve) -> None:
    sock.curve_serverkey = curve.server_public
    sock.curve_publickey = curve.public
    sock.curve_secretkey = curve.secret


log = logging.getLogger("imud.security")
REPEAT_LOG_S = 60.0   # a refused peer retries: say so once a minute per address (and key)
MAX_SAID = 4096       # addresses (and keys) remembered for that at most: bounded memory


class LogLimiter:
    """Whether to log a line about ``key`` (an address, an address and a key) now: at most
    once per ``every`` s for each key, so that a peer retrying in a loop cannot flood the
    journal. :meth:`due` is None while it keeps quiet, else how many times it kept quiet
    since it last spoke of that key. At most ``most`` keys are remembered (the quiet ones
    are forgotten first), so a peer with many addresses or keys costs no more memory."""

    def __init__(self, every: float = REPEAT_LOG_S, most: int = MAX_SAID):
        self.every, self.most = every, most
        self._said: dict = {}   # key -> [when last said, times asked since]

    def due(self, key, now: float | None = None) -> int | None:
        now = time.monotonic() if now is None else now
        if len(self._said) >= self.most and key not in self._said:
            self._said = {k: v for k, v in self._said.items() if now - v[0] < self.every}
            if len(self._said) >= self.most:
                self._said = {}
        said = self._said.setdefault(key, [-math.inf, 0])
        said[1] += 1
        if now - said[0] < self.every:
            return None
        quiet = said[1] - 1
        said[0], said[1] = now, 0
        return quiet


class _Authenticator(ThreadAuthenticator):
    """pyzmq's ZAP handler, which logs refused clients (address and public key) at warning
    level, each address and key at most once a minute with the attempts in between."""

    def __init__(self, ctx):
        super().__init__(ctx)
        self._status = b""
        self._said = LogLimiter()

    def _send_zap_reply(self, request_id, status_code, status_text, user_id="anonymous"):
        self._status = status_code
        super()._send_zap_reply(request_id, status_code, status_text, user_id)

    async def handle_zap_message(self, msg):
        self._status = b""
        await super().handle_zap_message(msg)
        if self._status == b"200" or len(msg) < 6:
            return
        address = msg[3].decode("utf-8", "replace")
        key = z85.encode(msg[6]).decode() if len(msg) > 6 and len(msg[6]) == 32 else "?"
        quiet = self._said.due((address, key))
        if quiet is not None:
            again = f" ({quiet + 1} attempts in the last minute)" if quiet else ""
            log.warning("refused a client from %s: its CURVE public key %s is not in the "
                        "authorized keys%s", address or "?", key, again)


def start_authenticator(ctx, curve: ServerCurve):
    """Accept CURVE clients whose public key is in ``authorized_dir`` (ZAP handler thread);
    log the ones refused."""
    auth = _Authenticator(ctx)
    auth.start()
    auth.configure_curve(domain="*", location=curve.authorized_dir)
    return auth


def split_tcp(endpoint: str) -> tuple[str, str] | None:
    """(host, port) of a ``tcp://HOST:PORT`` endpoint (IPv6 without its brackets), else None."""
    m = re.fullmatch(r"tcp://(\[[^\]]*\]|[^:\[\]]+):([^:]+)", endpoint)
    if not m:
        return None
    return m.group(1).strip("[]"), m.group(2)


def endpoint_problem(endpoint: str) -> str | None:
    """What is wrong with a ZeroMQ endpoint to bind, or None (so that a typo is a
    one-line configuration error, not a traceback from libzmq or urllib)."""
    if endpoint.startswith(("ipc://", "inproc://")):
        return None if endpoint.split("://", 1)[1] else "needs a path or name after ://"
    hp = split_tcp(endpoint)
    if hp is None:
        return "expected tcp://HOST:PORT, ipc://PATH or inproc://NAME"
    host, port = hp
    if port != "*" and not (port.isdigit() and int(port) <= 65535):
        return f"port {port!r} is not a number 0..65535 or *"
    if endpoint.startswith("tcp://["):
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            return f"[{host}] is not an IPv6 address"
    elif host != "*" and not re.fullmatch(r"[A-Za-z0-9_.%-]+", host):
        return f"host {host!r} is not an address, a host name, an interface or *"
    return None


def is_loopback(endpoint: str) -> bool:
    """True if a ZeroMQ endpoint is reachable from this host only.

    ipc:// and inproc:// are local; tcp:// is local only for 127.0.0.0/8,
    ::1 and ``localhost``. Wildcards (``*``, 0.0.0.0) and interface names
    are network addresses.
    """
    if endpoint.startswith(("ipc://", "inproc://")):
        return True
    hp = split_tcp(endpoint)
    return hp is not None and is_loopback_host(hp[0])


def is_loopback_host(host: str) -> bool:
    """True for an address in 127.0.0.0/8, ::1 (an IPv6 zone after ``%`` aside) and
    ``localhost``: an endpoint's host, or a peer's address from accept."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.split("%")[0]).is_loopback
    except ValueError:
        return False
