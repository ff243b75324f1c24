"""Crash-safe recordings of raw samples: append-only, chunked, checksummed.

A recording holds every raw sample (``imud.ring.Block``) of every device, as
the drivers delivered them, so ``imud replay`` can feed the core exactly the
same blocks again. docs/recording.md describes the format byte for byte;
in short (all integers little-endian)::

    offset 0   b"IMUDREC" + u8 version (2; 1 is read too)          8 bytes
    then       chunks: u8 type, u8 reserved=0, u16 device index,
                       u32 payload length, u32 crc32, payload
    chunk 1, 2 HEADER: JSON (UTF-8) with the device infos, in index order,
                       twice (version 2): a damaged first copy loses nothing
    then       DATA:   u32 n, u32 k, then f8 data (n,10), i8 host_ns (n),
                       i8 seq (n), f8 extra (n,k), each C order
    last       END:    JSON summary, written only by a clean close()

The crc32 (zlib) covers the 8 header bytes before it and the payload, so a
flipped bit in the type, index or length is caught like one in the samples.
Every chunk goes to the file in one ``write`` call, after the whole chunk is
encoded: a kill -9 or a power cut can only leave a torn last chunk. The
reader skips a torn or damaged chunk, finds the next one that checks out and
goes on, and reports what it skipped (bytes, and samples by their seq).

The writer never blocks its caller on the disk: ``write_block`` appends the
block to a per-device list in memory; a flush thread writes one DATA chunk
per device every ``flush_interval_s`` (at most 1 s) and, if asked, fsyncs
it. So after a crash at most the last interval is lost. The file is
unbuffered: a chunk counts as written (``samples``, the END summary) once
the kernel has taken all of it, so the counts are what the file holds. The
first write error stops the writing and is handed to ``on_error`` at once
(the daemon ends the recording and says so).
"""

from __future__ import annotations

import json
import mmap
import os
import re
import stat
import struct
import threading
import time
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from imud.config import MAX_DEVICES, name_problem
from imud.errors import ImudError, InputError
from imud.io.samples import check_rate
from imud.plain import plain
from imud.ring import Block
from imud.schema import IN_COLS, N_IN
from imud.settings import bad_chars, brief

MAGIC = b"IMUDREC"
VERSION = 2                  # 2: the HEADER chunk is written twice (docs/recording.md)
READ_VERSIONS = (1, 2)
FILE_HEADER = MAGIC + bytes([VERSION])           # 8 bytes at offset 0
MAX_EXTRA_COLS = 64

CHUNK_HEADER = 1
CHUNK_DATA = 2
CHUNK_END = 3
CHUNK_TYPES = {CHUNK_HEADER: "HEADER", CHUNK_DATA: "DATA", CHUNK_END: "END"}

FILE_INDEX = 0xFFFF          # device index of file-level chunks (HEADER, END)
_HEAD = struct.Struct("<BBHI")   # type, reserved, device index, payload length
_CRC = struct.Struct("<I")
CHUNK_OVERHEAD = _HEAD.size + _CRC.size          # 12 bytes before the payload
_DATA_HEAD = struct.Struct("<II")                 # n samples, k extra columns
MAX_PAYLOAD = 64 << 20       # a length above this is corruption, not data
MAX_ROWS_PER_CHUNK = 1 << 16  # bursts are split so one chunk stays small
ROW_BYTES = 8 * (N_IN + 2)   # data + host_ns + seq, without extra columns


class RecordingError(ImudError):
    """The recording could not be written (disk full, file vanished, ...)."""


# ------------------------------------------------------------------ encoding


def encode_chunk(ctype: int, index: int, payload: bytes) -> bytes:
    """One chunk: header, crc32 over header and payload, payload."""
    head = _HEAD.pack(ctype, 0, index, len(payload))
    crc = zlib.crc32(payload, zlib.crc32(head))
    return head + _CRC.pack(crc) + payload


def encode_data(block: Block) -> bytes:
    """The payload of a DATA chunk for one block (any number of samples)."""
    n = len(block.seq)
    extra = np.asarray(block.extra, dtype="<f8").reshape(n, -1)
    parts = [
        _DATA_HEAD.pack(n, extra.shape[1]),
        np.ascontiguousarray(block.data, dtype="<f8").reshape(n, N_IN).tobytes(),
        np.ascontiguousarray(block.host_ns, dtype="<i8").tobytes(),
        np.ascontiguousarray(block.seq, dtype="<i8").tobytes(),
        np.ascontiguousarray(extra).tobytes(),
    ]
    return b"".join(parts)


def decode_data(payload: bytes) -> Block:
    """A DATA chunk's payload back to a Block. Raises ValueError if malformed."""
    if len(payload) < _DATA_HEAD.size:
        raise ValueError("DATA payload shorter than its 8-byte count header")
    n, k = _DATA_HEAD.unpack_from(payload)
    want = _DATA_HEAD.size + n * (ROW_BYTES + 8 * k)
    if len(payload) != want:
        raise ValueError(f"DATA payload is {len(payload)} bytes, n={n} k={k} needs {want}")
    off = _DATA_HEAD.size
    data = np.frombuffer(payload, "<f8", n * N_IN, off).reshape(n, N_IN)
    off += 8 * n * N_IN
    host_ns = np.frombuffer(payload, "<i8", n, off)
    off += 8 * n
    seq = np.frombuffer(payload, "<i8", n, off)
    off += 8 * n
    extra = np.frombuffer(payload, "<f8", n * k, off).reshape(n, k)
    return Block(data.astype(np.float64), host_ns.astype(np.int64),
                 seq.astype(np.int64), extra.astype(np.float64))


def _jsonable(info: dict) -> dict:
    try:
        return json.loads(json.dumps(plain(info)))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"device info is not JSON-able: {exc}") from None


def empty_block(n_extra: int = 0) -> Block:
    return Block(np.empty((0, N_IN)), np.empty(0, np.int64), np.empty(0, np.int64),
                 np.empty((0, n_extra)))


def concat_blocks(blocks: list[Block], n_extra: int = 0) -> Block:
    if not blocks:
        return empty_block(n_extra)
    if len(blocks) == 1:
        return blocks[0]
    return Block(np.concatenate([b.data for b in blocks]),
                 np.concatenate([b.host_ns for b in blocks]),
                 np.concatenate([b.seq for b in blocks]),
                 np.concatenate([b.extra for b in blocks]))


# ------------------------------------------------------------------ writer


class RecordingWriter:
    """Append raw blocks of several devices to one recording file.

    ``devices`` maps device name to its info dict (model, serial, rate_hz,
    units, extra_cols, ...); the order is the device index in the file.
    ``write_block`` is cheap and thread-safe (it only queues a copy); the
    writer's own thread writes and flushes every ``flush_interval_s``.
    ``fsync`` makes each flush durable against power cuts (costs SD-card
    wear and latency on the Pi, so it is off by default). ``header``: more
    keys of the HEADER chunk (the daemon's clock mapping, docs/recording.md).
    """

    def __init__(self, path: str | Path, devices: dict[str, dict], *,
                 flush_interval_s: float = 0.5, fsync: bool = False,
                 max_pending_bytes: int = 256 << 20, header: dict | None = None,
                 on_error=None):
        if not devices:
            raise ValueError("a recording needs at least one device")
        if not 0.0 < flush_interval_s <= 1.0:
            raise ValueError("flush_interval_s must be in (0, 1] s: the format promises a flush every second")
        self.path = Path(path)
        self.flush_interval_s = float(flush_interval_s)
        self.fsync = bool(fsync)
        self.max_pending_bytes = int(max_pending_bytes)
        self.names = list(devices)
        self._index = {name: i for i, name in enumerate(self.names)}
        infos = []
        for name in self.names:
            info = _jsonable(dict(devices[name] or {}))
            info["name"] = name
            infos.append(info)
        self._n_extra = [len(info.get("extra_cols") or []) for info in infos]
        self.samples = {name: 0 for name in self.names}    # samples written to the file
        self.dropped = {name: 0 for name in self.names}    # samples lost (queue full, write error)
        self.bytes_written = 0
        self.error: str | None = None          # first problem, for the summary
        self.on_error = None                   # called with the first write error (any thread)
        self._io_failed = False                # a write failed: stop writing (the tail is suspect)
        self._pending: list[list[Block]] = [[] for _ in self.names]
        self._pending_bytes = 0
        # RLocks: a close() from a signal handler that interrupted write_block
        # must not deadlock (still, prefer closing from the main loop).
        self._lock = threading.RLock()         # guards _pending
        self._io_lock = threading.RLock()      # serialises file writes
        self._closed = False
        self._wake = threading.Event()
        header = {
            **_jsonable(dict(header or {})),
            "format": "imud-recording",
            "version": VERSION,
            "in_cols": IN_COLS,
            "created_unix_ns": time.time_ns(),
            "created_monotonic_ns": time.monotonic_ns(),
            "devices": infos,
        }
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # "x": never overwrite an existing recording (nothing recorded is lost);
            # unbuffered: what write() returned is in the kernel, so the counts are true
            self._f = open(self.path, "xb", buffering=0)
        except FileExistsError:
            raise RecordingError(f"{self.path}: exists; refusing to overwrite a recording") from None
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot create: {exc.strerror}") from None
        head = encode_chunk(CHUNK_HEADER, FILE_INDEX, json.dumps(header).encode())
        self._write(FILE_HEADER + head + head)   # the copy: a flipped bit loses no file
        self._sync(force_fsync=True)
        if self._io_failed:
            self._f.close()
            raise RecordingError(f"{self.path}: {self.error}")
        _fsync_dir(self.path.parent)   # the new file's name survives a power cut too
        self.on_error = on_error       # from here on (before, the constructor raises)
        self._thread = threading.Thread(target=self._run, name="recording-flush", daemon=True)
        self._thread.start()

    # -------------------------------------------------------------- API
    def write_block(self, name: str, block: Block) -> None:
        """Queue a copy of ``block`` of device ``name`` (written within a flush interval).

        Never blocks on the disk. A block of the wrong shape or one that does
        not fit the queue is counted in ``dropped`` (the first problem is kept
        in ``error``) rather than raised: the daemon must go on.
        """
        i = self._index.get(name)
        if i is None:
            raise KeyError(f"device {name!r} is not in this recording (has: {', '.join(self.names)})")
        n = len(block.seq)
        if n == 0:
            return
        k = self._n_extra[i]
        extra = np.asarray(block.extra, np.float64)
        if extra.size == 0 and k:
            extra = np.full((n, k), np.nan)
        if extra.shape != (n, k) or np.shape(block.data) != (n, N_IN) or np.shape(block.host_ns) != (n,):
            # a driver bug; the daemon must go on (and the other devices go on recording)
            with self._lock:
                self.dropped[name] += n
            self.error = self.error or (
                f"{name}: block shapes data {np.shape(block.data)}, host_ns {np.shape(block.host_ns)}, "
                f"seq {np.shape(block.seq)}, extra {np.shape(block.extra)} do not match "
                f"({n},{N_IN}), ({n},), ({n},), ({n},{k}); such blocks are dropped")
            return
        copy = Block(np.array(block.data, np.float64), np.array(block.host_ns, np.int64),
                     np.array(block.seq, np.int64), np.array(extra, np.float64))
        size = n * (ROW_BYTES + 8 * k)
        with self._lock:
            if self._closed:
                raise RecordingError(f"{self.path}: recording is closed")
            if self._pending_bytes + size > self.max_pending_bytes:
                self.dropped[name] += n   # disk stalled for long: count, never block the core
                return
            self._pending[i].append(copy)
            self._pending_bytes += size

    def flush(self) -> None:
        """Write everything queued as DATA chunks, flush (and fsync if configured)."""
        with self._lock:
            pending, self._pending = self._pending, [[] for _ in self.names]
            self._pending_bytes = 0
        with self._io_lock:
            for i, blocks in enumerate(pending):
                if not blocks:
                    continue
                block = concat_blocks(blocks, self._n_extra[i])
                for start in range(0, len(block), MAX_ROWS_PER_CHUNK):
                    part = _slice(block, start, start + MAX_ROWS_PER_CHUNK)
                    ok = self._write(encode_chunk(CHUNK_DATA, i, encode_data(part)))
                    with self._lock:
                        counts = self.samples if ok else self.dropped
                        counts[self.names[i]] += len(part)
            self._sync()

    def close(self) -> dict:
        """Flush, write the END chunk, close. Returns the summary. Idempotent."""
        with self._lock:
            if self._closed:
                return self.summary()
            self._closed = True
        self._wake.set()
        if self._thread is not threading.current_thread():
            self._thread.join(5.0)
        self.flush()
        summary = self.summary()
        with self._io_lock:
            self._write(encode_chunk(CHUNK_END, FILE_INDEX,
                                     json.dumps({**summary, "closed_unix_ns": time.time_ns()}).encode()))
            self._sync(force_fsync=True)   # a clean close is always durable
            try:
                self._f.close()
            except OSError as exc:
                self.error = self.error or f"close failed: {exc.strerror}"
        return self.summary()

    def summary(self) -> dict:
        return {"path": str(self.path), "samples": dict(self.samples),
                "dropped": dict(self.dropped), "bytes": self.bytes_written, "error": self.error}

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -------------------------------------------------------------- internals
    def _run(self) -> None:
        while not self._wake.wait(self.flush_interval_s):
            self.flush()

    def _write(self, data: bytes) -> bool:
        """One write call per chunk (more only if the kernel takes part of it): a crash
        tears at most this chunk. True once all of it is in the file."""
        if self._io_failed:
            return False
        view = memoryview(data)
        try:
            while view:
                n = self._f.write(view)
                if not n:
                    raise OSError(0, "the file took no bytes")
                self.bytes_written += n
                view = view[n:]
        except (OSError, ValueError) as exc:
            self._failed(f"write failed at byte {self.bytes_written}: "
                         f"{getattr(exc, 'strerror', None) or exc}")
            return False
        return True

    def _sync(self, force_fsync: bool = False) -> None:
        if self._io_failed or not (self.fsync or force_fsync):
            return
        try:
            os.fsync(self._f.fileno())
        except (OSError, ValueError) as exc:
            self._failed(f"fsync failed: {getattr(exc, 'strerror', None) or exc}")

    def _failed(self, text: str) -> None:
        self._io_failed = True
        self.error = self.error or text
        if self.on_error is not None:
            try:
                self.on_error(text)
            except Exception:   # the daemon's hook must not take the flush thread down
                pass


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass   # some file systems cannot sync a directory; the data is still flushed
    finally:
        os.close(fd)


def _slice(block: Block, a: int, b: int) -> Block:
    if a == 0 and b >= len(block):
        return block
    return Block(block.data[a:b], block.host_ns[a:b], block.seq[a:b], block.extra[a:b])


# ------------------------------------------------------------------ reader


@dataclass
class Chunk:
    offset: int        # byte offset of the chunk's first header byte
    ctype: int
    index: int
    payload: bytes


@dataclass
class Skip:
    """A stretch of the file the reader could not use, and why."""

    offset: int
    nbytes: int
    reason: str


@dataclass
class Recording:
    """A recording as read: device infos and every sample of every intact chunk."""

    path: str
    header: dict
    devices: dict[str, tuple[dict, Block]] = field(default_factory=dict)
    complete: bool = False          # END chunk seen: the writer closed cleanly
    end: dict | None = None         # END chunk's summary
    good_bytes: int = 0             # file bytes in the chunks read (and the file header)
    size: int = 0                   # file size
    skips: list[Skip] = field(default_factory=list)   # damaged or refused stretches, in order
    lost: dict[str, int] = field(default_factory=dict)  # samples missing across the skips (by seq)

    @property
    def problem(self) -> str | None:
        """The first skip's reason (with its byte offset), None for an intact file."""
        return self.skips[0].reason if self.skips else None

    @property
    def skipped_bytes(self) -> int:
        return sum(s.nbytes for s in self.skips)


def check_header(header: dict, where: str) -> list[dict]:
    """The device infos of a HEADER chunk, every value the readers use checked.

    The payload passed its checksum, so a bad value here was written so, or
    forged: it must give a one-line InputError, never a traceback or a quiet
    misreading (a name with "/" in an output path, "abc" as a rate).
    """
    def bad(what: str) -> InputError:
        return InputError(f"{where}: HEADER chunk: {what}")

    if header.get("format", "imud-recording") != "imud-recording":
        raise bad(f"format {brief(header.get('format'))}, expected 'imud-recording'")
    if "in_cols" in header and header["in_cols"] != IN_COLS:
        raise bad(f"in_cols {brief(header['in_cols'])}, this imud's are {IN_COLS}")
    for key in ("created_unix_ns", "created_monotonic_ns"):
        if key in header and not _is_ns(header[key]):
            raise bad(f"{key} {brief(header[key])}, expected a time in ns")
    clock = header.get("clock")
    if clock is not None and not (isinstance(clock, dict) and _is_ns(clock.get("utc_offset_ns", 0))):
        raise bad(f"clock {brief(clock)}, expected a mapping with utc_offset_ns in ns")
    infos = header.get("devices")
    if not isinstance(infos, list) or not 1 <= len(infos) <= MAX_DEVICES:
        raise bad(f"devices must be a list of 1 to {MAX_DEVICES} device infos, "
                  f"got {brief(infos)}")
    names = set()
    for i, info in enumerate(infos):
        if not isinstance(info, dict):
            raise bad(f"devices[{i}] is {brief(info)}, not a device info object")
        name = info.get("name")
        problem = name_problem(name)
        if problem:
            raise bad(f"devices[{i}].name {brief(name)} {problem}")
        if name in names:
            raise bad(f"devices[{i}].name {name!r} twice")
        names.add(name)
        if info.get("rate_hz") is not None:
            check_rate(info["rate_hz"], f"{where}: device {name}: rate_hz")
        cols = info.get("extra_cols") or []
        if not isinstance(cols, list) or len(cols) > MAX_EXTRA_COLS or not all(
                isinstance(c, str) and 0 < len(c) <= 64 and not bad_chars(c) for c in cols):
            raise bad(f"device {name}: extra_cols must be a list of at most {MAX_EXTRA_COLS} "
                      f"column names, got {brief(cols)}")
        if info.get("units") is not None and not isinstance(info["units"], dict):
            raise bad(f"device {name}: units must be a mapping, got {brief(info['units'])}")
        if info.get("t_clock", "device") not in ("host", "device"):
            raise bad(f"device {name}: t_clock {brief(info['t_clock'])}, expected 'host' or 'device'")
        if info.get("core_start") is not None and not isinstance(info["core_start"], dict):
            # its content is imud.io.core_state's to check: imud replay names what does not fit
            raise bad(f"device {name}: core_start must be a saved core state, got "
                      f"{brief(info['core_start'])}")
    return infos


def _is_ns(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and -2 ** 63 <= value < 2 ** 63


class _Reader:
    """Every intact chunk of a recording in file order, resynchronising after damage.

    A chunk that is torn, fails its crc32 or does not fit the header (device
    index, n and k against the length, n above MAX_ROWS_PER_CHUNK, samples
    that repeat or go back in seq) is skipped: the reader looks for the next
    position where a chunk of a known shape starts and checks out, and
    carries on from there; each skipped stretch is a ``Skip``. Reads through
    mmap, so a multi-gigabyte file costs no more memory than its samples.
    """

    def __init__(self, path: str | Path):
        self.path = str(path)
        self.skips: list[Skip] = []
        self.good_bytes = 0
        self.size = 0
        self.header: dict | None = None
        self.infos: list[dict] = []
        self.n_extra: list[int] = []
        self.complete = False
        self.end: dict | None = None
        self.lost: dict[str, int] = {}
        self._last_seq: list[int | None] = []
        self._gap: list[bool] = []   # a skip since the device's last chunk: count its seq gap

    def blocks(self) -> Iterator[tuple[int, Block]]:
        """(device index, Block) of every intact DATA chunk; the header is read first."""
        f, mm = self._open()
        with f, mm:
            offset = len(FILE_HEADER)
            self.good_bytes = offset
            while offset < self.size:
                chunk, problem = self._chunk_at(mm, offset)
                if problem is not None:
                    offset = self._skip(mm, offset, problem)
                    continue
                end = offset + CHUNK_OVERHEAD + len(chunk.payload)
                problem, block = self._take(chunk)
                if problem is not None:
                    self._note(offset, end - offset, problem)
                else:
                    self.good_bytes += end - offset
                    if block is not None:
                        yield chunk.index, block
                offset = end
        if self.header is None:
            where = self.skips[0].reason if self.skips else "no HEADER chunk"
            raise InputError(f"{self.path}: recording has no readable header ({where})")

    # ---- the file
    def _open(self):
        try:
            f = open(self.path, "rb")
        except OSError as exc:
            raise InputError(f"{self.path}: cannot read: {exc.strerror}") from None
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            f.close()
            raise InputError(f"{self.path}: not a regular file")
        self.size = st.st_size
        head = f.read(len(FILE_HEADER))
        if head[:len(MAGIC)] != MAGIC:
            f.close()
            raise InputError(f"{self.path}: not an imud recording (no {MAGIC!r} at offset 0)")
        if len(head) < len(FILE_HEADER):
            f.close()
            raise InputError(f"{self.path}: truncated at byte {len(head)}, inside the file header")
        if head[len(MAGIC)] not in READ_VERSIONS:
            f.close()
            raise InputError(f"{self.path}: recording format version {head[len(MAGIC)]}; "
                             f"this imud reads versions {', '.join(map(str, READ_VERSIONS))}")
        return f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)

    def _chunk_at(self, mm, offset: int):
        """(Chunk, None) if an intact chunk starts at ``offset``, else (None, why)."""
        if self.size - offset < CHUNK_OVERHEAD:
            return None, (f"torn chunk header at byte {offset} ({self.size - offset} of "
                          f"{CHUNK_OVERHEAD} bytes)")
        ctype, reserved, index, length = _HEAD.unpack_from(mm, offset)
        if ctype not in CHUNK_TYPES or reserved != 0 or length > MAX_PAYLOAD:
            return None, (f"corrupt chunk header at byte {offset} "
                          f"(type {ctype}, reserved {reserved}, length {length})")
        start = offset + CHUNK_OVERHEAD
        if start + length > self.size:
            return None, (f"torn {CHUNK_TYPES[ctype]} chunk at byte {offset} "
                          f"({self.size - start} of {length} payload bytes)")
        (crc,) = _CRC.unpack_from(mm, offset + _HEAD.size)
        payload = mm[start:start + length]
        if zlib.crc32(payload, zlib.crc32(mm[offset:offset + _HEAD.size])) != crc:
            return None, f"checksum mismatch in {CHUNK_TYPES[ctype]} chunk at byte {offset}"
        return Chunk(offset, ctype, index, payload), None

    def _skip(self, mm, offset: int, problem: str) -> int:
        """Note the damage at ``offset``; the offset of the next chunk that checks out."""
        nxt = self._resync(mm, offset + 1)
        self._note(offset, (self.size if nxt is None else nxt) - offset, problem)
        return self.size if nxt is None else nxt

    def _note(self, offset: int, nbytes: int, reason: str) -> None:
        self.skips.append(Skip(offset, nbytes, reason))
        self._gap = [True] * len(self._gap)

    def _resync(self, mm, start: int) -> int | None:
        """The first offset >= ``start`` where a whole chunk of a shape the header allows
        starts and passes its checksum. Candidates are found by their first four bytes
        (type, reserved, device index) and their length must fit the device's n and k,
        so a checksum is computed only for the rare position that looks like a chunk."""
        for m in self._candidates().finditer(mm, start):
            pos = m.start()
            if self.size - pos < CHUNK_OVERHEAD:
                return None
            ctype, _, index, length = _HEAD.unpack_from(mm, pos)
            if pos + CHUNK_OVERHEAD + length > self.size or length > MAX_PAYLOAD:
                continue
            body = pos + CHUNK_OVERHEAD
            if ctype == CHUNK_DATA:
                k = self.n_extra[index]
                n, rest = divmod(length - _DATA_HEAD.size, ROW_BYTES + 8 * k)
                if (length < _DATA_HEAD.size or rest or n > MAX_ROWS_PER_CHUNK
                        or _DATA_HEAD.unpack_from(mm, body) != (n, k)):
                    continue
            elif length == 0 or mm[body] != ord("{"):
                continue
            if self._chunk_at(mm, pos)[0] is not None:
                return pos
        return None

    def _candidates(self):
        """A regex of the first four bytes a chunk may start with here."""
        starts = [bytes([CHUNK_END, 0]) + b"\xff\xff"]
        if self.header is None:
            starts.append(bytes([CHUNK_HEADER, 0]) + b"\xff\xff")
        else:
            starts += [bytes([CHUNK_DATA, 0]) + struct.pack("<H", i) for i in range(len(self.infos))]
        return re.compile(b"|".join(re.escape(x) for x in starts))

    # ---- the chunks
    def _take(self, chunk: Chunk):
        """(problem or None, Block or None) of an intact chunk in the reading so far."""
        if self.header is None:
            if chunk.ctype != CHUNK_HEADER:
                return (f"{CHUNK_TYPES[chunk.ctype]} chunk at byte {chunk.offset} before "
                        "the HEADER"), None
            self.header = _parse_json(chunk, self.path)
            self.infos = check_header(self.header, self.path)
            self.n_extra = [len(info.get("extra_cols") or []) for info in self.infos]
            self._last_seq = [None] * len(self.infos)
            self._gap = [False] * len(self.infos)
            return None, None
        if chunk.ctype == CHUNK_HEADER:
            if _parse_json(chunk, self.path, strict=False) == self.header:
                return None, None            # the copy a version-2 writer puts after the first
            return f"second, different HEADER chunk at byte {chunk.offset}", None
        if self.complete:
            return f"data after the END chunk at byte {chunk.offset}", None
        if chunk.ctype == CHUNK_END:
            self.complete = True
            self.end = _parse_json(chunk, self.path, strict=False)
            return None, None
        i = chunk.index
        if i >= len(self.infos):
            return f"DATA chunk at byte {chunk.offset} names device {i} of {len(self.infos)}", None
        try:
            block = decode_data(chunk.payload)
        except ValueError as exc:
            return f"malformed DATA chunk at byte {chunk.offset}: {exc}", None
        name = self.infos[i]["name"]
        n = len(block.seq)
        if block.extra.shape[1] != self.n_extra[i]:
            return (f"DATA chunk at byte {chunk.offset} has {block.extra.shape[1]} extra "
                    f"columns, device {name} declares {self.n_extra[i]}"), None
        if n > MAX_ROWS_PER_CHUNK:
            return (f"DATA chunk at byte {chunk.offset} holds {n} samples, the format allows "
                    f"{MAX_ROWS_PER_CHUNK}"), None
        if n == 0:
            return None, None
        last = self._last_seq[i]
        if (last is not None and block.seq[0] <= last) or (n > 1 and np.any(np.diff(block.seq) <= 0)):
            return (f"DATA chunk at byte {chunk.offset} repeats or reorders samples of {name} "
                    f"(seq {block.seq[0]}..{block.seq[-1]} after {last})"), None
        if self._gap[i] and last is not None and block.seq[0] > last + 1:
            self.lost[name] = self.lost.get(name, 0) + int(block.seq[0] - last - 1)
        self._gap[i] = False
        self._last_seq[i] = int(block.seq[-1])
        return None, block


def iter_chunks(path: str | Path) -> Iterator[Chunk]:
    """The intact chunks in file order, as they are (no resynchronisation, no checks of
    their content): stops at the first torn or damaged one. Raises InputError if the
    file is not a recording. ``scan`` reads a whole file, damage and all."""
    r = _Reader(path)
    f, mm = r._open()
    with f, mm:
        offset = len(FILE_HEADER)
        while offset < r.size:
            chunk, _ = r._chunk_at(mm, offset)
            if chunk is None:
                return
            yield chunk
            offset += CHUNK_OVERHEAD + len(chunk.payload)


def scan(path: str | Path) -> Recording:
    """Read a whole recording; damage is reported in ``.skips`` and ``.lost``, not raised."""
    r = _Reader(path)
    parts: list[list[Block]] = []
    for index, block in r.blocks():
        while len(parts) < len(r.infos):
            parts.append([])
        parts[index].append(block)
    rec = Recording(str(path), r.header, complete=r.complete, end=r.end,
                    good_bytes=r.good_bytes, size=r.size, skips=r.skips, lost=r.lost)
    for i, info in enumerate(r.infos):
        blocks = parts[i] if i < len(parts) else []
        rec.devices[info["name"]] = (info, concat_blocks(blocks, r.n_extra[i]))
    return rec


def _parse_json(chunk: Chunk, path, strict: bool = True):
    try:
        value = json.loads(chunk.payload.decode("utf-8"))
        if not isinstance(value, dict):
            raise ValueError("not an object")
        return value
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        if strict:
            raise InputError(f"{path}: {CHUNK_TYPES[chunk.ctype]} chunk at byte {chunk.offset} "
                             f"is not valid JSON: {str(exc)[:100]}") from None
        return None


class TruncatedRecording(UserWarning):
    """The recording has damaged or torn chunks (a crash, a power cut, a bad medium)."""


def damage_report(rec: Recording) -> str | None:
    """One line on what a reading skipped, or None for an intact, closed file."""
    if rec.skips:
        lost = ", ".join(f"{name} {n}" for name, n in rec.lost.items() if n) or "none known"
        return (f"{rec.path}: {rec.problem}; skipped {rec.skipped_bytes} of {rec.size} bytes in "
                f"{len(rec.skips)} place(s), read {rec.good_bytes}; samples lost by their "
                f"sequence numbers: {lost}")
    if not rec.complete:
        return (f"{rec.path}: no END chunk (the writer did not close it); all {rec.size} bytes "
                "are intact")
    return None


def load_recording(path: str | Path) -> Recording:
    """The whole recording, every intact chunk: header, device infos, samples.

    Damage (a torn tail after a kill, a flipped bit, a zero-filled stretch)
    is skipped chunk by chunk and reported as one ``TruncatedRecording``
    warning naming the first byte offset, the bytes skipped and the samples
    lost; a file that is not a recording at all raises InputError.
    """
    rec = scan(path)
    report = damage_report(rec)
    if report is not None:
        warnings.warn(report, TruncatedRecording, stacklevel=3)
    return rec


def read_recording(path: str | Path) -> dict[str, tuple[dict, Block]]:
    """Every sample of every intact chunk: device name -> (info, Block)
    (``load_recording`` for the header too)."""
    return load_recording(path).devices


def utc_offset_ns(header: dict, info: dict) -> int | None:
    """UTC minus the clock of a device's ``t`` in a recording, or None when its ``t`` is
    not on the recording host's CLOCK_MONOTONIC (``t_clock``; files before it say nothing)."""
    if info.get("t_clock") != "host":
        return None
    clock = header.get("clock") if isinstance(header.get("clock"), dict) else {}
    if isinstance(clock.get("utc_offset_ns"), int):
        return clock["utc_offset_ns"]
    unix, mono = header.get("created_unix_ns"), header.get("created_monotonic_ns")
    return unix - mono if isinstance(unix, int) and isinstance(mono, int) else None


def iter_recording(path: str | Path) -> Iterator[tuple[str, Block]]:
    """(device name, Block) in file order, for playing a recording back; damaged
    chunks are skipped as ``scan`` does. Chunks of different devices interleave as
    the writer flushed them."""
    r = _Reader(path)
    for index, block in r.blocks():
        yield r.infos[index]["name"], block
