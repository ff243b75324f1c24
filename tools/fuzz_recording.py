"""Fuzz the recording reader: damaged, truncated, reordered and forged recordings.

    python tools/fuzz_recording.py [-n N] [--seed S]     # default 20000 cases

Each case is a recording of 1 to 3 devices (with and without extra columns,
format version 2, now and then version 1) made with the format's own
encoder, then: bits flipped, a stretch overwritten with random bytes or
zeros, the file cut short, a chunk repeated, dropped or moved, garbage put
between chunks, or a header value forged with a valid checksum (rate_hz
"abc", 1e308, 1e-300, true, a list; a name that is a list, "a/b" or twice;
extra_cols 3; t_clock, core_start, clock of the wrong type; ...), or a DATA
chunk of more samples than the format allows. A forged core_start that
passes the header check (a mapping of nonsense) must give imud replay's
one-line ConfigError when a core takes it, nothing else.
imud.io.recording.scan must either raise a one-line InputError or return
samples that are all samples that were written (bit for bit, each once, in
order); after local damage (flips, overwrites) every chunk the damage did
not touch must be recovered, and a forged header value that is not valid
must be refused. Anything else is a failure: a traceback, a hang, a damaged
or repeated sample accepted, a sound chunk lost.
"""

from __future__ import annotations

import functools
import json
import os
import random
import struct
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fuzzing import Campaign, arguments, outcome, report  # noqa: E402

import numpy as np  # noqa: E402

from imud.core.params import CoreParams  # noqa: E402
from imud.errors import ConfigError, InputError  # noqa: E402
from imud.io import recording as R  # noqa: E402
from imud.io.samples import Samples  # noqa: E402
from imud.replay import replay_blocks, start_of  # noqa: E402
from imud.ring import Block  # noqa: E402
from imud.schema import IN_COLS, N_IN  # noqa: E402

BAD_VALUES = {
    "rate_hz": ["abc", 1e308, 1e-300, True, [250.0], -1.0, 0, None, {"a": 1}],
    "name": [["imu0"], "a/b", "", "x" * 100, "../up", "imu0\n", 7, None],
    "extra_cols": [3, ["a"] * 1000, [1, 2], "abc", [""], {"a": 1}],
    "units": ["m/s^2", [1], 3],
    "t_clock": ["utc", 1, ["host"]],
    "core_start": ["abc", [1], 3, True],
}
HEADER_BAD = {   # values of the header itself, not of a device
    "clock": ["abc", [1], {"utc_offset_ns": 1e300}, {"utc_offset_ns": 10 ** 30}, {"utc_offset_ns": True}],
    "created_unix_ns": [1.5, "x", 10 ** 40, None],
}
FORGED_STATES = [   # pass the header check; import_core_state must refuse them cleanly
    {}, {"format": 1}, {"format": 1, "arrays": []}, {"format": 1, "rate_hz": 100.0, "arrays": {"calib": 3}},
    {"format": 1, "rate_hz": 100.0, "arrays": {"state": {"dtype": "<f8", "shape": "x", "data": 5}}},
    {"format": 1, "rate_hz": 250.0, "params": {"n": "many"}, "arrays": {}},
    {"format": 1, "rate_hz": 100.0, "params": [1], "arrays": {"calib": {"data": "!!"}}},
]


def build(rng: random.Random):
    """(bytes of a recording, device infos, chunk spans [(start, end, device index or None)],
    samples per device {seq: row bytes})."""
    version = 1 if rng.random() < 0.1 else R.VERSION
    n_dev = rng.randint(1, 3)
    infos = []
    for i in range(n_dev):
        k = rng.choice([0, 0, 4])
        infos.append({"name": f"dev{i}", "kind": "fake", "rate_hz": rng.choice([100.0, 250.0]),
                      "extra_cols": [f"x{j}" for j in range(k)], "units": {"t": "s"}})
    header = json.dumps({"format": "imud-recording", "version": version, "in_cols": IN_COLS,
                         "created_unix_ns": 1, "created_monotonic_ns": 2, "devices": infos}).encode()
    head = R.encode_chunk(R.CHUNK_HEADER, R.FILE_INDEX, header)
    out = bytearray(R.MAGIC + bytes([version]) + head + (head if version >= 2 else b""))
    spans = [(len(R.FILE_HEADER), len(R.FILE_HEADER) + len(head), None)]
    if version >= 2:
        spans.append((spans[0][1], spans[0][1] + len(head), None))
    seqs = [rng.randrange(10 ** 6) for _ in infos]
    blocks = [[] for _ in infos]
    gen = np.random.default_rng(rng.randrange(2 ** 32))
    for _ in range(rng.randint(1, 12)):
        i = rng.randrange(n_dev)
        n = rng.randint(1, 40)
        k = len(infos[i]["extra_cols"])
        seq = np.arange(seqs[i], seqs[i] + n, dtype=np.int64)
        if rng.random() < 0.2:
            seq[n // 2:] += rng.randint(1, 5)     # a device gap inside the chunk
        seqs[i] = int(seq[-1]) + 1 + (rng.randint(1, 3) if rng.random() < 0.2 else 0)
        block = Block(gen.uniform(-50, 50, (n, N_IN)), gen.integers(0, 2 ** 62, n), seq,
                      gen.uniform(-1, 1, (n, k)))
        chunk = R.encode_chunk(R.CHUNK_DATA, i, R.encode_data(block))
        spans.append((len(out), len(out) + len(chunk), i))
        out += chunk
        blocks[i].append(block)
    written = [R.concat_blocks(b, len(info["extra_cols"])) for b, info in zip(blocks, infos)]
    if rng.random() < 0.8:
        end = R.encode_chunk(R.CHUNK_END, R.FILE_INDEX, json.dumps({"samples": {}}).encode())
        spans.append((len(out), len(out) + len(end), None))
        out += end
    return bytes(out), infos, spans, written


def _same_samples(block: Block, want: Block) -> str | None:
    """None if every sample of ``block`` is one of ``want`` (by seq), bit for bit."""
    idx = np.searchsorted(want.seq, block.seq)
    if len(block) and (idx.max() >= len(want) or np.any(want.seq[idx] != block.seq)):
        return "a sample with a seq that was not written"
    for got, exp in ((block.data, want.data[idx]), (block.host_ns, want.host_ns[idx]),
                     (block.extra, want.extra[idx])):
        if got.tobytes() != np.ascontiguousarray(exp).tobytes():
            return "a sample whose values are not those written"
    return None


def forge_header(raw: bytes, infos: list[dict], rng: random.Random) -> tuple[bytes, str, bool]:
    """The recording with one header value replaced (both copies, checksums made valid)."""
    bad = [dict(d) for d in infos]
    at = len(R.FILE_HEADER)                      # the first HEADER chunk: after magic and version
    _, _, _, length = struct.unpack_from("<BBHI", raw, at)
    body = at + R.CHUNK_OVERHEAD
    header = json.loads(raw[body:body + length])
    r = rng.random()
    if r < 0.15:
        key = rng.choice(list(HEADER_BAD))
        value = rng.choice(HEADER_BAD[key])
        header[key] = value
        refuse = True
    else:
        key = "core_start" if r < 0.25 else rng.choice(list(BAD_VALUES))
        value = rng.choice(FORGED_STATES if r < 0.25 else BAD_VALUES[key])
        target = rng.randrange(len(bad))
        bad[target][key] = value
        if key == "name" and value is None:
            del bad[target]["name"]
        refuse = not valid_value(key, value)
    if rng.random() < 0.15 and len(bad) > 1:
        bad[-1]["name"] = infos[0]["name"]
        bad[0]["name"] = infos[0]["name"]
        key, value, refuse = "name", "twice", True
    header["devices"] = bad
    head = R.encode_chunk(R.CHUNK_HEADER, R.FILE_INDEX, json.dumps(header).encode())
    version = raw[at - 1]
    rest = raw[at + (2 if version >= 2 else 1) * (R.CHUNK_OVERHEAD + length):]
    return raw[:at] + head + (head if version >= 2 else b"") + rest, f"{key}={value!r}"[:60], refuse


def valid_value(key, value) -> bool:
    if key == "rate_hz":
        return value is None or (not isinstance(value, bool) and isinstance(value, (int, float))
                                 and 0.1 <= value <= 100000)
    if key == "extra_cols":
        return isinstance(value, list) and len(value) <= R.MAX_EXTRA_COLS and \
            all(isinstance(c, str) and c for c in value)
    if key in ("units", "core_start"):
        return isinstance(value, dict)
    return False


def mutate(raw, infos, spans, rng):
    """(mutated bytes, label, damaged byte range or None, expect refusal)."""
    b = bytearray(raw)
    r = rng.random()
    if r < 0.35:
        lo = rng.randrange(8, len(b))
        hi = lo
        for _ in range(rng.randint(1, 8)):
            pos = min(len(b) - 1, lo + rng.randrange(0, 64))
            b[pos] ^= 1 << rng.randrange(8)
            hi = max(hi, pos + 1)
        return bytes(b), f"bits flipped in {lo}..{hi}", (lo, hi), False
    if r < 0.50:
        lo = rng.randrange(8, len(b))
        hi = min(len(b), lo + rng.randint(1, 400))
        fill = bytes(hi - lo) if rng.random() < 0.5 else bytes(rng.randrange(256) for _ in range(hi - lo))
        b[lo:hi] = fill
        return bytes(b), f"bytes {lo}..{hi} overwritten", (lo, hi), False
    if r < 0.62:
        cut = rng.randrange(0, len(b))
        return bytes(b[:cut]), f"cut at {cut}", (cut, len(b)), False
    if r < 0.75:
        data = [s for s in spans if s[2] is not None]
        a, z, _ = rng.choice(data)
        op = rng.random()
        if op < 0.5:
            b[z:z] = raw[a:z]
            return bytes(b), f"chunk {a} repeated", None, False
        if op < 0.75:
            del b[a:z]
            return bytes(b), f"chunk {a} dropped", None, False
        piece = raw[a:z]
        del b[a:z]
        b[len(b):] = piece
        return bytes(b), f"chunk {a} moved to the end", None, False
    if r < 0.85:
        a, _, _ = rng.choice(spans[1:]) if len(spans) > 1 else spans[0]
        junk = bytes(rng.randrange(256) for _ in range(rng.randint(1, 300)))
        b[a:a] = junk
        return bytes(b), f"{len(junk)} garbage bytes before {a}", (a, a + len(junk)), False
    if r < 0.99:
        forged, label, refuse = forge_header(raw, infos, rng)
        return forged, f"header {label}", None, refuse
    b += big_chunk(len(infos[0]["extra_cols"]))
    return bytes(b), "a DATA chunk of 65541 samples", None, False


@functools.lru_cache(maxsize=None)
def big_chunk(k: int) -> bytes:
    n = R.MAX_ROWS_PER_CHUNK + 5
    big = Block(np.zeros((n, N_IN)), np.zeros(n, np.int64),
                np.arange(10 ** 7, 10 ** 7 + n, dtype=np.int64), np.zeros((n, k)))
    return R.encode_chunk(R.CHUNK_DATA, 0, R.encode_data(big))


def check(path: Path, label, damage, refuse, spans, written) -> str | None:
    try:
        rec = R.scan(path)
    except InputError as exc:
        msg = str(exc)
        if "\n" in msg or len(msg) > 600:
            return f"message not one short line: {msg[:200]!r}"
        outcome("refused")
        if refuse:
            return None
        if damage is not None:    # refused only if both copies of the header were hit
            heads = [s for s in spans if s[2] is None and s[0] < 200][:2]
            if all(damage[0] < z and a < damage[1] for a, z, _ in heads):
                return None
            if damage[0] < 8:
                return None
        if label.startswith("cut at") and damage[0] < spans[0][1]:
            return None
        return f"refused: {msg[:200]}"
    if refuse:
        return "forged header value accepted"
    outcome("read" if not rec.skips else "read, damage reported")
    for info, block in rec.devices.values():
        if isinstance(info.get("core_start"), dict):
            problem = _start_from(info["core_start"])
            if problem:
                return problem
    for i, (name, (info, block)) in enumerate(rec.devices.items()):
        if len(block) and np.any(np.diff(block.seq) <= 0):
            return f"{name}: samples repeated or out of order"
        wrong = _same_samples(block, written[i])
        if wrong:
            return f"{name}: {wrong}"
        if damage is not None:   # every chunk the damage did not touch is there
            got = set(block.seq.tolist())
            lost = [a for a, z, d in spans if d == i and not (a < damage[1] and damage[0] < z)
                    and not SPAN_SEQS[(a, z)] <= got]
            if lost:
                return f"{name}: sound chunk(s) at {lost[:3]} lost"
    return None


SPAN_SEQS: dict = {}   # (start, end) of a DATA chunk -> its seqs


def _start_from(saved: dict) -> str | None:
    """A core taking a forged saved state as imud replay would: a ConfigError or nothing."""
    samples = Samples(np.zeros((1, N_IN)), 100.0, "dev0", start=saved)
    params, start, _ = start_of(samples, None)
    try:
        replay_blocks(iter(()), params or CoreParams(), 100.0, start)
    except ConfigError as exc:
        if "\n" in str(exc) or len(str(exc)) > 300:
            return f"core_start: message not one short line: {str(exc)[:200]!r}"
        outcome("core_start refused")
        return None
    return None if start is None else "core_start: a forged state was taken"


def run(n: int, seed: int = 0):
    rng = random.Random(seed)
    camp = Campaign("recordings", limit_s=5.0, total=n)
    shm = "/dev/shm" if os.path.isdir("/dev/shm") else None
    with tempfile.TemporaryDirectory(prefix="fuzz-rec-", dir=shm) as d:
        path = Path(d) / "r.imudrec"
        for _ in range(n):
            raw, infos, spans, written = build(rng)
            SPAN_SEQS.clear()
            for a, z, i in spans:
                if i is not None:
                    SPAN_SEQS[(a, z)] = set(R.decode_data(raw[a + R.CHUNK_OVERHEAD:z]).seq.tolist())
            data, label, damage, refuse = mutate(raw, infos, spans, rng)
            path.write_bytes(data)
            camp.case(label, check, path, label, damage, refuse, spans, written)
    return camp.done()


if __name__ == "__main__":
    args = arguments(__doc__, 20000)
    sys.exit(report(run(args.n, args.seed)))
