"""C functions and memory fences for jitted code that runs without the GIL.

The daemon's hot path (imud.consumer) waits, takes samples from the rings,
runs the core and sends to ZeroMQ entirely in numba-compiled code: on a
small machine a Python thread wake costs several times what the work of a
sample does. The calls it needs are declared here by symbol name
(``numba.types.ExternalFunction``), so numba's on-disk cache stays valid
across processes: libc's clock, poll, read and write, and libzmq's
``zmq_send`` / ``zmq_getsockopt`` on the very socket pyzmq created (its
``underlying`` handle). Pointers and sizes are passed as ``uintp``
(``array.ctypes.data``) and ssize_t comes back as ``intp``, as the C ABI has
them on Linux, 64-bit (x86_64, aarch64) and 32-bit (armv7l) alike. A
``struct timespec`` is two int64 words where time_t is 64-bit, two int32
words in one int64 where it is 32-bit (Debian bookworm's armhf, 32-bit
Raspberry Pi OS): :data:`TIMESPEC_32`. numba types a Python int by its
size, as intp (32 bits there) when it is small: Python code passes
``np.int64`` values into jitted functions, so that a call compiled at start
(imud warm) has the signature of every later call.

Only the sockets' hot sends go through here; everything else about them
(options, CURVE, binding, the rare JSON messages) stays with pyzmq, in the
same thread.
"""

from __future__ import annotations

import ctypes
import sys
import sysconfig

import llvmlite.binding as llvm
import zmq
from numba import njit, types
from numba.extending import intrinsic

if sys.byteorder != "little":  # the wire is little-endian; the jitted path writes native words
    raise ImportError("imud's live path needs a little-endian machine")

CLOCK_MONOTONIC = 1
TIMER_ABSTIME = 1
POLLIN = 1
ZMQ_DONTWAIT = 1
ZMQ_SNDMORE = 2
ZMQ_EVENTS = 15
ZMQ_POLLIN = 1
# struct timespec {time_t tv_sec; long tv_nsec}: 8 bytes where time_t is 32-bit
TIMESPEC_32 = sysconfig.get_config_var("SIZEOF_TIME_T") == 4
# numba types a Python int constant as intp, 32 bits on armv7l: the words built from
# shifted constants are made here, as ints too large for 32 bits (typed int64)
_POLLIN_WORD = POLLIN << 32   # struct pollfd's events, in the high half of a word


def _libzmq_path() -> str:
    """The file of the libzmq pyzmq loaded (bundled or system), found in this process's maps."""
    seen = []
    with open("/proc/self/maps") as maps:
        for line in maps:
            path = line.rsplit(None, 1)[-1] if "/" in line else ""
            if "zmq" in path and ".so" in path and path not in seen:
                seen.append(path)
    for path in sorted(seen, key=lambda p: "libzmq" not in p):   # the library first, then pyzmq's own
        try:
            if hasattr(ctypes.CDLL(path), "zmq_send"):
                return path
        except OSError:
            continue
    raise ImportError(f"cannot find the libzmq that pyzmq {zmq.__version__} uses (looked at {seen})")


LIBZMQ = _libzmq_path()
llvm.load_library_permanently(LIBZMQ)   # symbols by name for the JIT, also when loaded from cache

_u, _i32, _ssize = types.uintp, types.int32, types.intp
zmq_send = types.ExternalFunction("zmq_send", _i32(_u, _u, _u, _i32))
zmq_getsockopt = types.ExternalFunction("zmq_getsockopt", _i32(_u, _i32, _u, _u))
clock_gettime = types.ExternalFunction("clock_gettime", _i32(_i32, _u))
clock_nanosleep = types.ExternalFunction("clock_nanosleep", _i32(_i32, _i32, _u, _u))
poll = types.ExternalFunction("poll", _i32(_u, _u, _i32))
read = types.ExternalFunction("read", _ssize(_i32, _u, _u))
write = types.ExternalFunction("write", _ssize(_i32, _u, _u))


PR_SET_NAME = 15   # prctl(2)


def name_os_thread(name: str) -> None:
    """Name the calling thread for top -H and /proc (Linux; 15 characters; else nothing)."""
    try:
        ctypes.CDLL(None).prctl(PR_SET_NAME, name.encode()[:15], 0, 0, 0)
    except (OSError, AttributeError):
        pass


@intrinsic
def fence(typingctx):
    """A sequentially consistent memory fence (LLVM ``fence seq_cst``).

    The rings are lock-free across threads that share no lock: the producer
    fences between writing a slot and publishing it by advancing ``head``,
    the consumer between reading ``head`` and reading the slots. x86 orders
    stores anyway, but the Raspberry Pi's arm64 does not.
    """
    def codegen(context, builder, signature, args):
        builder.fence("seq_cst")
        return context.get_dummy_value()

    return types.void(), codegen


@njit(cache=True, nogil=True)
def now_ns(ts) -> int:
    """CLOCK_MONOTONIC in ns (``ts``: int64[2] scratch for the timespec); time.monotonic_ns's axis."""
    clock_gettime(CLOCK_MONOTONIC, ts.ctypes.data)
    if TIMESPEC_32:   # a compile-time constant: numba keeps one branch
        return (ts[0] & 0xFFFFFFFF) * 1_000_000_000 + (ts[0] >> 32)
    return ts[0] * 1_000_000_000 + ts[1]


@njit(cache=True, nogil=True)
def sleep_until_ns(deadline_ns, ts) -> None:
    """Sleep to an absolute CLOCK_MONOTONIC time (returns at once if it has passed)."""
    if TIMESPEC_32:
        ts[0] = deadline_ns // 1_000_000_000 | (deadline_ns % 1_000_000_000) << 32
    else:
        ts[0] = deadline_ns // 1_000_000_000
        ts[1] = deadline_ns % 1_000_000_000
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, ts.ctypes.data, 0)


@njit(cache=True, nogil=True)
def eventfd_signal(fd, scratch) -> None:
    """Add 1 to an eventfd (``scratch``: int64[1]); fd < 0: nothing."""
    if fd >= 0:
        scratch[0] = 1
        write(fd, scratch.ctypes.data, 8)


@njit(cache=True, nogil=True)
def eventfd_wait(fd, timeout_ms, scratch) -> bool:
    """Wait up to ``timeout_ms`` for an eventfd to be signalled and clear it; True if it was."""
    scratch[0] = fd | _POLLIN_WORD   # struct pollfd {int fd; short events; short revents}
    r = poll(scratch.ctypes.data, 1, timeout_ms)
    if r > 0:
        read(fd, scratch.ctypes.data, 8)   # non-blocking fd: clears the count
        return True
    return False
