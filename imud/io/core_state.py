"""A core's whole state as a recording carries it: the header's ``core_start``
(docs/recording.md), what the daemon saves at a recording's first sample so that
its replay starts where the live core was.

A plain JSON value: ``format`` (1), ``rate_hz``, ``params`` (the core settings)
and ``arrays``: the arrays of ``Core.get_state(calibration=True)``, each as its
dtype, shape and bytes, deflated and in base64 (the buffers are mostly empty).
The file passed its crc32, so what does not fit here was written by another
imud or forged: ``import_core_state`` names it and changes nothing.
"""

from __future__ import annotations

import base64
import dataclasses
import zlib

import numpy as np

from imud.core.pipeline import STATE_ARRAYS, Core
from imud.errors import ConfigError
from imud.plain import plain

FORMAT = 1


def export_core_state(core: Core) -> dict:
    """``core``'s whole state, its calibration as applied and its parameters, JSON-able."""
    return {"format": FORMAT, "rate_hz": core.rate_hz, "params": dataclasses.asdict(core.params),
            "arrays": {name: {"dtype": np.lib.format.dtype_to_descr(a.dtype), "shape": list(a.shape),
                              "data": base64.b64encode(zlib.compress(a.tobytes(), 6)).decode()}
                       for name, a in core.get_state(calibration=True).items()}}


def import_core_state(core: Core, saved: dict) -> None:
    """Take an ``export_core_state`` of a core with the same parameters (n, zv_buffer) and
    rate, in place; ConfigError naming what does not fit (nothing changed then)."""
    if not isinstance(saved, dict) or saved.get("format") != FORMAT or \
            not isinstance(saved.get("arrays"), dict):
        raise ConfigError(f"core state: not a saved core state (format {FORMAT})")
    if saved.get("rate_hz") != core.rate_hz:
        raise ConfigError(f"core state: saved at {str(saved.get('rate_hz'))[:40]} Hz, this "
                          f"core runs at {core.rate_hz} Hz")
    new = {}
    for name in ("calib", *STATE_ARRAYS):   # what get_state(calibration=True) gives, not copied
        dst = getattr(core.arrays, name)
        src = saved["arrays"].get(name)
        src = src if isinstance(src, dict) else {}   # a forged file: named below
        descr = np.lib.format.dtype_to_descr(dst.dtype)   # plain: as JSON gives it back
        if plain(src.get("dtype")) != plain(descr) or src.get("shape") != list(dst.shape):
            raise ConfigError(f"core state: {name} was saved as {str(src.get('shape'))[:40]} "
                              f"by another layout; this core's is {list(dst.shape)} (another "
                              "imud version or other parameters)")
        try:
            # inflated at most to the array's size: a forged deflate bomb stops there
            raw = zlib.decompressobj().decompress(base64.b64decode(src["data"]), dst.nbytes + 1)
            new[name] = np.frombuffer(raw, dst.dtype).reshape(dst.shape)
        except (KeyError, ValueError, TypeError, zlib.error) as exc:
            raise ConfigError(f"core state: {name}: unreadable ({str(exc)[:80]})") from None
    core.set_state(new)

