"""The control commands (docs/protocol.md, "Control"), run in the consumer thread.

Each command is a function ``(daemon, request) -> dict`` in COMMANDS; it
raises ImudError for a request it cannot carry out, which ``handle`` turns
into the one-line error reply. Commands run between two blocks of the
consumer, so they never race the cores.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time

import numpy as np

from imud import __version__, procfs, wire
from imud.daemon.bias_capture import BiasCapture
from imud.daemon.control import error
from imud.errors import ImudError
from imud.settings import MAX_STR, bad_chars, brief

log = logging.getLogger("imud.daemon")


def handle(d, req: dict) -> dict:
    """Run one control command on the daemon ``d``; the reply to send."""
    cmd = req.get("cmd")
    fn = COMMANDS.get(cmd)
    if fn is None:
        return error(f"unknown command {brief(cmd)} (known: {', '.join(COMMANDS)})")
    try:
        result = fn(d, req)
    except ImudError as exc:
        return error(f"{cmd}: {exc}")
    return {"ok": True, **result}


def targets(d, req: dict) -> list:
    """The DeviceRunners a request is about: its ``device``, or all."""
    name = req.get("device")
    if name is None:
        return list(d.runners)
    if not isinstance(name, str) or name not in d.by_name:
        raise ImudError(f"device: no device {brief(name)} (known: {', '.join(d.by_name)})")
    return [d.by_name[name]]


def cmd_ping(d, req):
    return {"pong": True, "protocol": wire.PROTOCOL_VERSION, "version": __version__}


# /proc's names -> the status reply's
STATUS_MEMORY = (("VmRSS", "rss"), ("RssAnon", "anon"), ("RssFile", "file"))


def memory_mib(by_mapping: bool = False) -> dict:
    """This process's resident memory in MiB, rounded to 0.1: ``rss`` (all of it),
    ``anon`` and ``file`` (imud.procfs.memory_mib), part of the status reply.

    From /proc/self/status, cheap (the status command); ``by_mapping``: summed over
    /proc/self/smaps (imud.procfs.mapped_memory_mib), for the ready line, which under
    qemu-user then leaves the emulator out.
    """
    mem = procfs.mapped_memory_mib() if by_mapping else procfs.memory_mib()
    return {name: round(mem[key], 1) for key, name in STATUS_MEMORY if key in mem}


def cmd_status(d, req):
    return {"daemon": {"version": __version__, "protocol": wire.PROTOCOL_VERSION,
                       "pid": os.getpid(), "uptime_s": time.monotonic() - d.started,
                       "memory_mib": memory_mib(),
                       "recording": d.record_path, "recording_error": d.record_error,
                       "publisher": d.pub.counters(),
                       "control_requests": d.control.requests,
                       "pub_endpoint": d.pub.endpoint, "ctl_endpoint": d.control.endpoint},
            "devices": {r.name: d.device_status(r) for r in targets(d, req)}}


def cmd_devices(d, req):
    return {"devices": [{**dataclasses.asdict(r.info), "raw_columns": r.raw_columns(),
                         "core": dataclasses.asdict(r.core_cfg)} for r in d.runners]}


def cmd_reset(d, req):
    rs = targets(d, req)
    for r in rs:
        r.core.reset()
        log.info("device %s: core state reset", r.name)
    return {"reset": [r.name for r in rs]}


def cmd_set(d, req):
    params = req.get("params")
    if not isinstance(params, dict) or not params:
        raise ImudError('params: expected an object of core settings, e.g. {"beta": 0.05}')
    rs = targets(d, req)
    new = [r.core.validate(params, "core", "params") for r in rs]  # all, before any change
    old = [r.core.params for r in rs]
    done = 0
    try:
        for r, p in zip(rs, new):
            grown = r.core.set_params(p)
            done += 1
            log.info("device %s: core parameters set: %s%s", r.name, brief(params),
                     f" ({', '.join(grown)} reallocated)" if grown else "")
    except Exception:
        for r, p in zip(rs[:done], old):   # all or nothing: the devices already changed go back
            r.core.set_params(p)
        raise
    for r, p in zip(rs, new):
        r.core_cfg = p
    return {"set": [r.name for r in rs], "params": params}


def cmd_record_start(d, req):
    path = req.get("path")
    if not isinstance(path, str) or not path or len(path) > MAX_STR or bad_chars(path):
        raise ImudError("path: expected the file to record to (a path without control characters)")
    lease = req.get("lease_s")
    if lease is not None and (isinstance(lease, bool) or not isinstance(lease, (int, float))
                              or not 0.1 <= lease <= 3600):
        raise ImudError(f"lease_s: expected a number of seconds in [0.1, 3600], got {brief(lease)}")
    return d.record_start(path, None if lease is None else float(lease))


def cmd_record_renew(d, req):
    return d.record_renew()


def cmd_record_stop(d, req):
    return d.record_stop()


def cmd_bias_capture(d, req):
    seconds = req.get("seconds", d.dcfg.bias_capture_time)
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not 0 < seconds <= 600:
        raise ImudError(f"seconds: expected a number in (0, 600], got {seconds!r}")
    rs = targets(d, req)
    for r in rs:
        r.capture = BiasCapture(float(seconds), r.info.rate_hz, d.dcfg.bias_capture_timeout + seconds)
        r.status_dirty = True
        log.info("device %s: gyro bias capture over the next %g s of rest", r.name, seconds)
    d.keep_history()
    return {"capturing": [r.name for r in rs], "seconds": seconds}


def cmd_bias_clear(d, req):
    rs = targets(d, req)
    for r in rs:
        r.bias = np.zeros(3)
        r.core.set_runtime_gyro_bias(None)
        r.capture = None
        r.status_dirty = True
    d.keep_history()
    return {"cleared": [r.name for r in rs]}


COMMANDS = {
    "ping": cmd_ping,
    "status": cmd_status,
    "devices": cmd_devices,
    "reset": cmd_reset,
    "set": cmd_set,
    "record_start": cmd_record_start,
    "record_renew": cmd_record_renew,
    "record_stop": cmd_record_stop,
    "bias_capture": cmd_bias_capture,
    "bias_clear": cmd_bias_clear,
}
