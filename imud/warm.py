"""Compile ahead of time what the daemon and replay run, into numba's cache.

The core, the consumer loop, the rings and the drivers' sample loops are
compiled by numba on first use and kept in its cache (NUMBA_CACHE_DIR), so
later processes load machine code instead of compiling it. :func:`warm`
runs :data:`STEPS` and counts what numba had to compile (``imud warm``,
imud/cli/warm.py). :func:`ensure_compiled` is the daemon's start: it loads
from the cache, and when the cache is cold it first runs ``imud warm`` as a
child process, so that the compiler's memory (about 300 MB) goes with the
child, then unmaps LLVM's code (:func:`release_llvm_pages`).

numba checks a cached function against its own source file only (mtime and
size), not against the files of the functions it calls or inlines: after an
edit or a ``git pull`` that changes imud/core/motion.py alone,
kernel.process_block, which has motion's steps compiled into it, would load
the old code. :func:`drop_stale_cache` therefore keys all of imud's cache on
one digest of every file with jitted code; :func:`warm` (the daemon's start,
``imud warm``) and the test session call it first.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib
import mmap
import os
import re
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from llvmlite import binding as llvm
from numba.core import config as numba_config
from numba.core import event
from numba.core.caching import FunctionCache
from numba.core.registry import CPUDispatcher

from imud.config import FakeDeviceConfig
from imud.consumer import warm as warm_consumer
from imud.core import kernel
from imud.core.params import CoreParams
from imud.core.pipeline import Core
from imud.devices.fake import FakeDevice
from imud.gate import pump as gate_pump
from imud.errors import ImudError
from imud.schema import N_IN

EXTEND_EVERY_S = 10.0   # while a child compiles, ask systemd for more start time this often
EXTEND_BY_S = 60.0      # ... this much beyond now (sd_notify EXTEND_TIMEOUT_USEC)
STAMP = "imud-sources.sha256"   # in each of imud's cache directories: the digest it was filled for
PACKAGE = Path(__file__).resolve().parent


# ---------------------------------------------------------------- the steps


def _fake_device(n_devices: int) -> None:
    FakeDevice(FakeDeviceConfig(name="warm", trajectory="kuka_linear", rest_before=0.0,
                                rest_after=0.0, ring_capacity=16)).open()   # open() compiles play


def _core(n_devices: int) -> None:
    Core(CoreParams(), 100.0).process(np.zeros((2, N_IN)))


def _gate(n_devices: int) -> None:
    gate_pump(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(1, np.uint8),
              np.zeros(3, np.int64), np.int64(0), np.zeros(2, np.int64))   # past its deadline: returns at once


# (what, function of the number of devices): the daemon needs them all, replay the core
STEPS = [
    ("consumer loop, rings, time base and core", warm_consumer),
    ("fake device", _fake_device),
    ("core as replay calls it", _core),
    ("data socket gate", _gate),
]


class ColdCache(Exception):
    """numba was about to compile an imud function (raised by :func:`warm` with ``probe``)."""


@dataclass
class Report:
    seconds: float = 0.0
    compiled: int = 0       # imud functions numba compiled (0: everything came from the cache)
    steps: list = field(default_factory=list)   # (what, seconds, compiled)


class _Compiles(event.Listener):
    """numba's ``numba:compile`` event, raised when numba starts compiling a function (a
    cache hit loads without it): counts imud's functions, or raises ColdCache at the
    first one when probing."""

    def __init__(self, probe: bool):
        self.probe = probe
        self.count = 0

    def on_start(self, ev):
        func = ev.data["dispatcher"].py_func
        module = getattr(func, "__module__", None) or ""
        if module == "imud" or module.startswith("imud."):
            if self.probe:
                raise ColdCache(f"{module}.{func.__qualname__}")
            self.count += 1

    def on_end(self, ev):
        pass


def _cached_dispatchers(package: Path) -> list:
    """Every jitted function of ``package`` that numba caches (its modules with jitted code
    imported)."""
    out = []
    for path in sorted(package.rglob("*.py")):
        if "njit(" not in path.read_text(encoding="utf-8"):
            continue
        parts = path.relative_to(package.parent).with_suffix("").parts
        module = importlib.import_module(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
        out += [f for f in vars(module).values()
                if isinstance(f, CPUDispatcher) and isinstance(f._cache, FunctionCache)]
    return out


def drop_stale_cache(package: Path = PACKAGE) -> int:
    """Remove imud's (``package``'s) compiled code from numba's cache when any file with
    jitted code has changed since it was compiled (module doc); the number of files removed."""
    functions = _cached_dispatchers(package)
    digest = hashlib.sha256()
    for name in sorted({f.py_func.__code__.co_filename for f in functions}):
        digest.update(Path(name).relative_to(package).as_posix().encode() + b"\0")
        digest.update(Path(name).read_bytes())
    stamp_text = digest.hexdigest() + "\n"
    removed = 0
    for folder in sorted({Path(f.stats.cache_path) for f in functions}):
        stamp = folder / STAMP
        try:
            if stamp.read_text() == stamp_text:
                continue
        except OSError:
            pass   # no stamp yet: what is there may be of any version
        try:
            for entry in folder.iterdir():
                if entry.suffix in (".nbi", ".nbc"):
                    entry.unlink(missing_ok=True)
                    removed += 1
            if folder.is_dir():
                tmp = folder / f".{STAMP}.{os.getpid()}"
                tmp.write_text(stamp_text)
                os.replace(tmp, stamp)
        except OSError:
            pass   # not ours to write (a read-only install): numba does not use it either
    return removed


def warm(n_devices: int = 1, say=None, probe: bool = False) -> Report:
    """Run :data:`STEPS` for ``n_devices`` devices; ``say(text)`` is told each step
    as it starts and ends. With ``probe``: raise ColdCache at the first function numba
    would compile, before compiling it. Stale cache entries go first (drop_stale_cache)."""
    drop_stale_cache()
    report = Report()
    counter = _Compiles(probe)
    t0 = time.perf_counter()
    with event.install_listener("numba:compile", counter):
        for what, step in STEPS:
            if say:
                say(f"{what} ...")
            before, t = counter.count, time.perf_counter()
            step(n_devices)
            dt, n = time.perf_counter() - t, counter.count - before
            report.steps.append((what, dt, n))
            if say:
                say(f"{what}: {dt:.2f} s, " + (f"{n} functions compiled" if n else "from the cache"))
    report.seconds = time.perf_counter() - t0
    report.compiled = counter.count
    return report


def cache_description() -> str:
    """Where numba keeps imud's compiled code: the directory its locator picked for the
    core, NUMBA_CACHE_DIR if this user can write there, else beside the sources or in
    ~/.cache/numba (numba.core.caching tries them in this order and takes no read-only
    one)."""
    where = kernel.core_step.stats.cache_path
    cache_dir = numba_config.CACHE_DIR
    if not cache_dir:
        return f"{where} (NUMBA_CACHE_DIR unset)"
    if os.path.realpath(where).startswith(os.path.realpath(cache_dir) + os.sep):
        return f"{cache_dir} (NUMBA_CACHE_DIR)"
    return f"{where} (NUMBA_CACHE_DIR {cache_dir} is not writable for this user)"


def host_cpu() -> str:
    """The CPU numba compiles for; part of every cache key (NUMBA_CPU_NAME overrides it)."""
    return numba_config.CPU_NAME or llvm.get_host_cpu_name()


def release_llvm_pages() -> int:
    """Unmap from this process the pages of LLVM's library (libllvmlite.so) that
    importing numba and loading from its cache touched; returns the bytes released.

    Once the compiled code is loaded, nothing runs LLVM's code again unless numba
    must compile something new, and then the kernel maps the pages back from the
    file. Only read-only mappings without a private copy of any page are released
    (MADV_DONTNEED there drops nothing but the mapping). On a Linux kernel that maps
    file pages in large folios this is most of the daemon's resident set.
    """
    libc = ctypes.CDLL(None, use_errno=True)
    libc.madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    maps, cur = [], None
    with open("/proc/self/smaps") as f:
        for line in f:
            m = re.match(r"([0-9a-f]+)-([0-9a-f]+) (\S+) \S+ \S+ \S+\s*(.*)", line)
            if m:
                cur = None
                if m.group(4).endswith("/libllvmlite.so") and "w" not in m.group(3):
                    cur = {"start": int(m.group(1), 16), "end": int(m.group(2), 16)}
                    maps.append(cur)
            elif cur is not None and line.startswith(("Rss:", "Anonymous:")):
                key, value = line.split()[:2]
                cur[key.rstrip(":")] = int(value) * 1024
    released = 0
    for m in maps:
        if m.get("Anonymous", 1) == 0 and m.get("Rss", 0) > 0:
            if libc.madvise(m["start"], m["end"] - m["start"], mmap.MADV_DONTNEED) == 0:
                released += m["Rss"]
    return released


# ---------------------------------------------------------------- the daemon's start


def ensure_compiled(cfg, log, stop=None, notify=None) -> Report:
    """Load the daemon's compiled code for ``cfg``, then release LLVM's pages. On a
    cold cache compile first in a child process (``imud warm``), whose compiler memory
    goes away with it. ``stop`` (a threading.Event, set by the daemon's SIGINT/SIGTERM
    handler) kills that child at once and raises KeyboardInterrupt; ``notify`` (sd_notify)
    extends systemd's start timeout while it compiles."""
    n = len(cfg.devices)
    try:
        report = warm(n, probe=True)
        log.info("compiled code loaded from the numba cache %s in %.2f s", cache_description(),
                 report.seconds)
    except ColdCache as exc:
        log.info("numba cache %s has no compiled %s: compiling now in a child process "
                 "(imud warm; 1-2 min on a 2-core x86 VM, several times that on a Raspberry "
                 "Pi; at install: docs/install-pi.md)", cache_description(), exc)
        t = time.perf_counter()
        warm_in_child(n, stop, notify=notify, log=log)
        report = warm(n)
        if report.compiled:
            log.warning("numba did not keep what imud warm compiled (is %s writable by this "
                        "user, for CPU %s?): compiled %d functions in the daemon",
                        cache_description(), host_cpu(), report.compiled)
        log.info("compiled in %.1f s; later starts load it from the cache",
                 time.perf_counter() - t)
    log.info("%.0f MiB of LLVM's code released (resident again only if numba compiles)",
             release_llvm_pages() / 2**20)
    return report


def warm_in_child(n_devices: int, stop=None, argv=None, notify=None, log=None) -> None:
    """``imud warm --devices N`` (or ``argv``) in a child process; its step lines go where
    the daemon logs (through ``log`` at info, so in the journal's format too; else to
    stderr). While it runs, ``notify`` is sent systemd's EXTEND_TIMEOUT_USEC
    every EXTEND_EVERY_S (TimeoutStartSec is for a hung compile, not a slow one) and a
    STATUS= that says why."""
    argv = argv or [sys.executable, "-m", "imud", "warm", "--devices", str(n_devices)]
    t0 = time.monotonic()
    child = subprocess.Popen(argv, stdout=sys.stderr if log is None else subprocess.PIPE,
                             text=True)
    reader = None
    if log is not None:
        def forward():   # the child's lines into the daemon's log, until the child closes its end
            with child.stdout:
                for line in child.stdout:
                    log.info("%s", line.rstrip())

        reader = threading.Thread(target=forward, name="imud-warm-log", daemon=True)
        reader.start()
    stop = stop or threading.Event()
    extended = -EXTEND_EVERY_S
    try:
        while (code := child.poll()) is None:
            now = time.monotonic() - t0
            if notify is not None and now - extended >= EXTEND_EVERY_S:
                extended = now
                notify(f"EXTEND_TIMEOUT_USEC={int(EXTEND_BY_S * 1e6)}\n"
                       f"STATUS=compiling (imud warm) for {now:.0f} s; later starts load it")
            if stop.wait(0.1):
                raise KeyboardInterrupt
    finally:
        if child.poll() is None:
            child.kill()   # a compile holds the GIL: only a signal's default action ends it now
            child.wait()
        if reader is not None:
            reader.join(2.0)   # the child's last lines
    if code != 0:
        raise ImudError(f"compiling with `imud warm` failed (exit status {code})")
