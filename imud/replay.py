"""Run a core over recorded samples, as the daemon's consumer would: the engine of replay and evaluate.

The core is built the one way (``Core(params, rate, calibration)``, with the
calibration file the parameters name) and fed block by block. Chunk
invariance (tests/core/test_core_chunks.py) makes the block size irrelevant
to the result; blocks only let the caller report progress on long inputs.
With ``smooth`` the offline smoother (imud/smoothing.py, non-causal) runs over
the whole run afterwards, on the calibrated samples the core saw.

A recording the daemon started mid-session carries each core's state at its
first sample (``Samples.start``, imud.io.core_state); a
replay started from it gives the states the daemon had, one from a fresh
core does not (it first has to find rest, gravity and offsets again).
:func:`start_of` decides which to do.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator

import numpy as np

from imud.calibration.files import calibration_for
from imud.config import load_config
from imud.core.kernel import calibrate_block
from imud.core.params import CORE_PRESETS, CoreParams
from imud.core.pipeline import Core
from imud.errors import ConfigError, UsageError
from imud.io.core_state import import_core_state
from imud.io.readers import read_samples
from imud.io.samples import Samples
from imud.schema import (FLAG_BAD_DT, FLAG_BAD_VALUE, IN_ACC, IN_GYR, IN_MAG, IN_T, N_IN, N_OUT,
                         N_SEG, OUT, OUT_COLS, SEG_COLS)
from imud.settings import build, replace_validated
from imud.smoothing import smooth as smooth_run
from imud.table import Table

BLOCK = 1 << 15   # samples per call of the core: progress granularity only


def bad_samples(out: np.ndarray) -> int:
    """Output rows the core flagged and skipped (bad value or bad dt)."""
    flags = out[:, OUT["flags"]].astype(np.int64)
    return int(((flags & (FLAG_BAD_VALUE | FLAG_BAD_DT)) != 0).sum())


@dataclass
class CoreRun:
    out: np.ndarray      # (N, N_OUT) per-sample output, schema.OUT_COLS
    segs: np.ndarray     # (M, N_SEG) completed motion segments, schema.SEG_COLS
    seconds: float       # wall time of building the core and processing (and smoothing)
    smooth: np.ndarray | None = None   # (N, len(SMOOTH_COLS)) the offline smoother's, schema.SMOOTH_COLS

    @property
    def bad_samples(self) -> int:
        return bad_samples(self.out)


def replay_blocks(blocks: Iterable[np.ndarray], params: CoreParams, rate_hz: float,
                  start: dict | None = None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(out, segs) of each block of samples (N, N_IN) through one new core with ``params``
    (from the saved state ``start`` when given): a stream of any length in the memory of
    one block. The core is built at the call, so a state that does not fit raises its
    ConfigError here, before any block."""
    core = new_core(params, rate_hz, start)
    return (core.process(data) for data in blocks)


def new_core(params: CoreParams, rate_hz: float, start: dict | None = None) -> Core:
    """A core with ``params`` and the calibration they name, from the saved state ``start``."""
    core = Core(params, rate_hz, calibration_for(params))
    if start is not None:
        import_core_state(core, start)
    return core


def replay(samples: Samples, params: CoreParams, progress: Callable[[int], None] | None = None,
           block: int = BLOCK, start: dict | None = None, smooth: bool = False) -> CoreRun:
    """Every sample of ``samples`` through a new core with ``params``; ``progress(done)`` per block.
    ``start``: a saved core state (imud.io.core_state) to begin from instead of a fresh one;
    ``smooth``: the offline smoother's columns too (``CoreRun.smooth``)."""
    t0 = time.perf_counter()
    n = len(samples)
    outs, segs = [np.empty((0, N_OUT))], [np.empty((0, N_SEG))]
    core = new_core(params, samples.rate_hz, start)
    for a in range(0, n, block):
        out, seg = core.process(samples.data[a:a + block])
        outs.append(out)
        segs.append(seg)
        if progress is not None:
            progress(a + len(out))
    out = np.concatenate(outs)
    smoothed = None
    if smooth:
        a = core.arrays
        data = calibrate_block(np.ascontiguousarray(samples.data, np.float64), a.calib[0])
        smoothed = smooth_run(data, out, a.vqf_params, a.vqf_coeffs, samples.has_mag and params.filter != "6d")
    return CoreRun(out, np.concatenate(segs), time.perf_counter() - t0, smoothed)


def device_params(cfg, samples: Samples) -> CoreParams:
    """The core parameters ``samples`` run with under the configuration ``cfg``: a
    recording's device (it has ``seq``) with its ``devices[].core`` overrides, else ``core``."""
    if samples.seq is not None:
        for dev in cfg.devices:
            if dev.name == samples.name:
                return cfg.device_core(dev)
    return cfg.core


def start_of(samples: Samples, params: CoreParams | None) -> tuple[CoreParams | None, dict | None, str]:
    """(parameters, saved state or None, what was decided, for the user) for replaying
    ``samples``. A recording's saved core state is used with the parameters it was saved
    with when ``params`` is None or equal to them; other parameters start a fresh core."""
    saved = samples.start
    if not isinstance(saved, dict):
        return params, None, ""
    try:
        if not isinstance(saved.get("params") or {}, dict):
            raise ConfigError("core: the saved settings are not a mapping")
        recorded = replace_validated(CoreParams(), saved.get("params") or {}, "core", "recording")
    except ConfigError as exc:
        return params, None, f"{samples.name}: the recording's core settings are not this imud's " \
                             f"({exc}); replaying from a fresh core"
    if params is not None and dataclasses.asdict(params) != dataclasses.asdict(recorded):
        return params, None, (f"{samples.name}: the core settings differ from the daemon's when it "
                              "started recording: replaying from a fresh core (without -c, the "
                              "replay starts from the daemon's state)")
    return recorded, saved, f"{samples.name}: starting from the daemon's core state at the recording's start"


# ------------------------------------------------------------------ the Python API


class Output(Table):
    """The core's output, one row per sample: the columns of docs/replay-output.md
    (schema.OUT_COLS), then ``seq`` and ``utc`` when the input has them; ``segments``:
    the motion segments (schema.SEG_COLS) as a Table."""

    def __init__(self, columns, data, segments: Table):
        super().__init__(columns, data)
        self.segments = segments


def _output(run: CoreRun, samples: Samples) -> Output:
    cols, data = list(OUT_COLS), [run.out]
    if samples.seq is not None:
        cols.append("seq")
        data.append(np.asarray(samples.seq, float)[:, None])
    if samples.utc is not None:
        cols.append("utc")
        data.append(samples.utc[:, None])
    return Output(cols, np.hstack(data), Table(SEG_COLS, run.segs))


def process(acc, gyr, mag=None, *, t=None, rate_hz: float | None = None,
            preset: str = "default", **settings) -> Output:
    """Run the core over arrays: ``acc`` (N, 3) m/s², ``gyr`` (N, 3) rad/s, ``mag``
    (N, 3) µT or None, sensor frame (CONVENTIONS.md); time from ``t`` (N,) s or
    ``rate_hz``. ``preset`` and core ``settings`` as in a configuration's ``core``
    section (docs/config.md), e.g. ``beta=0.05, frame="sensor"``."""
    acc, gyr = np.asarray(acc, float), np.asarray(gyr, float)
    n = len(acc)
    if acc.shape != (n, 3) or gyr.shape != (n, 3):
        raise UsageError(f"acc and gyr: expected (N, 3) arrays, got {acc.shape} and {gyr.shape}")
    data = np.full((n, N_IN), np.nan)
    data[:, IN_ACC], data[:, IN_GYR] = acc, gyr
    if mag is not None:
        mag = np.asarray(mag, float)
        if mag.shape != (n, 3):
            raise UsageError(f"mag: expected an (N, 3) array, got {mag.shape}")
        data[:, IN_MAG] = mag
    if t is None:
        if not rate_hz:
            raise UsageError("give the sample times t or the rate rate_hz")
        data[:, IN_T] = np.arange(n) / float(rate_hz)
    else:
        data[:, IN_T] = np.asarray(t, float).reshape(n)
        if rate_hz is None:
            dt = np.diff(data[:, IN_T])
            dt = dt[np.isfinite(dt) & (dt > 0)]
            if not len(dt):
                raise UsageError("t: no increasing sample times to take the rate from; give rate_hz")
            rate_hz = float(1.0 / np.median(dt))
    if preset not in CORE_PRESETS:
        raise UsageError(f"preset: {preset!r} is none of {', '.join(CORE_PRESETS)}")
    params = build(CoreParams, {**CORE_PRESETS[preset], **settings}, "core", "process()")
    samples = Samples(data, float(rate_hz), "arrays")
    return _output(replay(samples, params), samples)


def process_file(path, device: str | None = None, config=None, cold: bool = False) -> Output:
    """Run the core over a file imud reads (CSV, BROAD HDF5, recording), as ``imud replay``
    does: with ``config``'s core settings (a path, default the built-in), and for a
    recording from the daemon's saved state and settings (``cold``: a fresh core)."""
    samples = read_samples(path, device)
    cfg = load_config(config)
    params = device_params(cfg, samples)
    start = None
    if not cold:
        chosen, start, _ = start_of(samples, params if config is not None else None)
        params = chosen or params
    return _output(replay(samples, params, start=start), samples)
