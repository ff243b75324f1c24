"""The daemon's life cycle: devices -> rings -> consumer thread -> cores -> publisher.

Threads:

- one per device (the driver's own) pushes stamped SI samples into the
  device's ring and signals the shared ``wake`` (an eventfd);
- the consumer runs imud.consumer.run, jitted and without the GIL: it waits
  on ``wake``, takes every waiting sample of each device as one block, runs
  the device's core on it (gyro bias and calibration first) and publishes
  raw, orientation and motion rows of the whole block at once. It comes
  back to Python here (same thread) for the rest: segment reports, device
  status, the heartbeat, the watchdog, recording and bias capture (from the
  history it keeps when asked), last values for new subscribers, and the
  control commands (imud.daemon.commands), between blocks, so they never
  race the cores;
- the control thread (imud.daemon.control) owns the REP socket and hands
  requests over;
- the main thread waits for SIGTERM/SIGINT.

Nothing in the consumer waits on a subscriber: sends are non-blocking.
"""

from __future__ import annotations

import dataclasses
import datetime
import logging
import signal
import threading
import time
from collections import deque

import numpy as np
import zmq

from imud import __version__, schema, wire
from imud.calibration.files import calibration_for, store_gravity
from imud.config import Config
from imud.consumer import (C_HIST_LOST, C_HIST_N, C_NSEG, C_SEG_LOST, C_SEQ_GAPS, R_FIRST,
                           Consumer, warm)
from imud.core.pipeline import Core
from imud.daemon import clock, commands
from imud.daemon.control import ControlServer
from imud.daemon.runner import DeviceRunner
from imud.daemon import sdnotify
from imud.native import name_os_thread
from imud.devices import make_device
from imud.errors import ConfigError, ImudError
from imud.io.core_state import export_core_state
from imud.io.recording import RecordingWriter
from imud.plain import plain
from imud.publisher import Publisher
from imud.ring import Block, Wake
from imud.security import is_loopback, load_server, start_authenticator
from imud.warm import ensure_compiled

log = logging.getLogger("imud.daemon")

MAX_WAIT = 0.1  # s: longest the consumer stays in its jitted loop without a reason to leave
SUB_POLL = 0.01  # s: shortest time between two looks for new subscriptions (each costs a
                 # syscall in ZeroMQ)
STATUS_MIN_GAP = 0.1  # s: shortest time between two status messages of a device


class Daemon:
    """``compile_in_child``: on a cold numba cache compile in an ``imud warm`` child
    process (imud.warm.ensure_compiled), as ``imud run`` does; else in this process."""

    def __init__(self, cfg: Config, compile_in_child: bool = False):
        self.cfg = cfg
        self.compile_in_child = compile_in_child
        self.dcfg = cfg.daemon
        self.wake = Wake()   # signalled by drivers (per sample), alerted by control and status
        self.stopping = threading.Event()
        self._devices_stopped = threading.Event()
        self.runners: list[DeviceRunner] = []
        self.by_name: dict[str, DeviceRunner] = {}
        self.recorder = None
        self.record_path: str | None = None
        self.record_error: str | None = None      # why the last recording ended by itself
        self._record_ended: dict | None = None    # its record_stop reply, kept for the client
        self._record_failure: str | None = None   # a write error, set by the writer's thread
        self._lease_s: float | None = None        # the recording ends if not renewed within
        self._lease_until = 0.0
        self.pub = None
        self.consumer: Consumer | None = None
        self.control = None
        self.ctx = None
        self.auth = None
        self.started = time.monotonic()
        self.first_publish_ns = 0
        self.clock = clock.measure()   # monotonic -> UTC, measured again at every heartbeat
        self.exit_code = 0
        self._status_events: deque[str] = deque()
        self._consumer = threading.Thread(target=self._consume, name="consumer", daemon=True)

    # ------------------------------------------------------------- set-up
    def check_config(self):
        """Fail before opening anything: devices, endpoints, CURVE keys."""
        src, d = self.cfg.source, self.dcfg
        if not self.cfg.devices:
            raise ConfigError(f"{src}: devices: none configured; the daemon runs only the devices "
                              "a configuration names (config/imud.yaml has the simulated one, "
                              "kind: fake)")
        have_keys = bool(d.curve_server_key)
        if not is_loopback(d.ctl_endpoint) and not have_keys:
            raise ConfigError(f"{src}: daemon.ctl_endpoint: {d.ctl_endpoint} is a network address; "
                              "it needs CURVE: set daemon.curve_server_key and "
                              "daemon.curve_authorized_dir (make them with `imud keys DIR`)")
        if d.curve_data and not have_keys:
            raise ConfigError(f"{src}: daemon.curve_data: true needs daemon.curve_server_key "
                              "and daemon.curve_authorized_dir")
        if have_keys:
            return load_server(d.curve_server_key, d.curve_authorized_dir, f"{src}: daemon")
        return None

    def open_devices(self) -> None:
        if self.compile_in_child:   # before any driver runs
            ensure_compiled(self.cfg, log, self.stopping, sdnotify.notify)
        else:
            warm(len(self.cfg.devices))
        for i, dc in enumerate(self.cfg.devices):
            try:
                dev = make_device(dc, self._on_status)
            except ImportError as exc:
                raise ImudError(f"devices[{i}] {dc.name}: driver {dc.kind!r} not available: {exc}") from None
            dev.open()   # DeviceNotFound: one line, exit 1
            try:
                info = dev.info()
                core_cfg = self.cfg.device_core(dc)
                core = Core(core_cfg, info.rate_hz, calibration_for(core_cfg))
            except BaseException:
                dev.close()  # not in self.runners yet: shutdown() would not close it
                raise
            dev.ring.wake = self.wake
            r = DeviceRunner(dev, info, core, core_cfg)
            r.index = len(self.runners)
            self.runners.append(r)
            self.by_name[r.name] = r
            log.log(logging.WARNING if info.simulated else logging.INFO,
                    "device %s: %s %s serial %s at %g Hz%s", r.name, info.kind, info.model,
                    info.serial, info.rate_hz,
                    " - SIMULATED: no sensor, every message says so" if info.simulated else "")

    def open_sockets(self, curve) -> None:
        self.ctx = zmq.Context()
        if curve is not None:
            self.auth = start_authenticator(self.ctx, curve)
        d = self.dcfg
        simulated = {r.name for r in self.runners if r.info.simulated}
        try:
            self.pub = Publisher(self.ctx, d.pub_endpoint, d.sndhwm,
                                 curve if d.curve_data else None, simulated,
                                 devices=[r.name for r in self.runners], gate=d.pub_gate)
        except (zmq.ZMQError, OSError) as exc:   # OSError: the gate's listener (imud.gate)
            raise ImudError(f"daemon.pub_endpoint: cannot bind {d.pub_endpoint}: {exc}") from None
        try:
            self.control = ControlServer(self.ctx, d.ctl_endpoint, self.wake, curve,
                                         on_fail=self._control_failed)
        except zmq.ZMQError as exc:
            raise ImudError(f"daemon.ctl_endpoint: cannot bind {d.ctl_endpoint}: {exc}") from None
        if not d.curve_data and not is_loopback(d.pub_endpoint):
            log.info("data socket %s is open to the network without CURVE (daemon.curve_data)",
                     d.pub_endpoint)
        rs = self.runners
        self.consumer = Consumer([r.name for r in rs], [r.dev.ring for r in rs],
                                 [r.core for r in rs], [r.counters for r in rs], self.wake,
                                 self.pub.sock.underlying,
                                 [r.info.t_clock == "host" for r in rs], simulated)
        self.pub.native = self.consumer
        self.pub.set_utc_offset(self.clock.offset_ns)
        log.info("publishing on %s%s, control on %s%s", self.pub.endpoint,
                 " (CURVE)" if d.curve_data else "", self.control.endpoint,
                 " (CURVE)" if curve is not None else "")

    # ------------------------------------------------------------- life cycle
    def run(self, install_signals: bool = True) -> int:
        curve = self.check_config()
        if install_signals:
            for sig in (signal.SIGTERM, signal.SIGINT):
                signal.signal(sig, lambda *_: self.stopping.set())
        try:
            self.open_devices()
            self.open_sockets(curve)
            if self.dcfg.record_path:
                self.record_start(self.dcfg.record_path)
            for r in self.runners:
                r.dev.start()
            sdnotify.ready()   # devices open, cores compiled, sockets bound
            self._consumer.start()
            self.control.start()
            mem = commands.memory_mib(by_mapping=True)
            log.info("ready: %d device(s) in %.2f s, %s MiB resident (%s anonymous)",
                     len(self.runners), time.monotonic() - self.started, mem.get("rss", "?"),
                     mem.get("anon", "?"))
            while not self.stopping.wait(0.2):
                pass
            log.info("stopping")
        finally:
            self.shutdown()
        return self.exit_code

    def shutdown(self) -> None:
        self.stopping.set()
        sdnotify.stopping()
        for r in self.runners:
            try:
                r.dev.stop(timeout=0.3)
            except Exception:
                log.exception("device %s: stop failed", r.name)
        self._devices_stopped.set()
        self.wake.alert()
        if self._consumer.is_alive():
            self._consumer.join(0.5)
        if self.control is not None:
            self.control.stop()
        if self.recorder is not None:
            self.record_stop()
        for r in self.runners:
            self._store_gravity(r)
        for r in self.runners:
            try:
                r.dev.close()
            except Exception:
                log.exception("device %s: close failed", r.name)
        if self.pub is not None:
            self.pub.close()
        if self.auth is not None:
            self.auth.stop()
        if self.ctx is not None:
            self.ctx.destroy(linger=0)
        log.debug("shut down")

    @staticmethod
    def _store_gravity(r) -> None:
        """core.gravity_store: the |g| the core learned goes into its calibration file
        (sec. 3.4.2), for the next start; a failure is logged, never fatal."""
        cfg = r.core_cfg
        g = r.core.learned_gravity() if cfg.gravity_store and cfg.calibration else None
        if g is None:
            return
        when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        try:
            store_gravity(cfg.calibration, g, when)
            log.info("device %s: |g| %.5f m/s^2 stored in %s", r.name, g, cfg.calibration)
        except ImudError as exc:
            log.error("device %s: |g| not stored: %s", r.name, exc)

    def _control_failed(self) -> None:  # control thread
        log.critical("stopping: no control socket")
        self.exit_code = 1
        self.stopping.set()

    def _on_status(self, dev, status) -> None:  # driver thread
        self._status_events.append(dev.name)
        self.wake.alert()

    # ------------------------------------------------------------- consumer
    def _consume(self) -> None:
        name_os_thread("imud-consumer")
        try:
            self._consume_loop()
        except Exception:
            log.critical("consumer failed; stopping", exc_info=True)
            self.exit_code = 1
            self.stopping.set()

    def _consume_loop(self) -> None:
        now = time.monotonic()
        next_hb = next_status = next_wd = now
        wd_period = (sdnotify.watchdog_interval_s() or 0.0) / 2
        sub_every_ns = int(SUB_POLL * 1e9)
        batch_ns = int(self.dcfg.batch_period * 1e9)
        while True:
            final = self._devices_stopped.is_set()  # last pass: their final status is queued
            until = min(now + MAX_WAIT, next_hb, next_status, next_wd if wd_period else next_hb)
            dirty = [r.last_status for r in self.runners if r.status_dirty]
            if dirty:
                until = min(until, min(dirty) + STATUS_MIN_GAP)
            why = self.consumer.run(0 if final else int(until * 1e9), sub_every_ns, batch_ns)
            if why & R_FIRST and not self.first_publish_ns:
                self.first_publish_ns = time.monotonic_ns()
                log.info("first sample published %.3f s after start", time.monotonic() - self.started)
            # new subscribers get the last values before anything else is sent from Python
            self.pub.poll_subscriptions()
            for r in self.runners:
                self._after_run(r)
            self.control.serve_pending(self.handle)
            while self._status_events:
                name = self._status_events.popleft()
                r = self.by_name.get(name)
                if r is not None:
                    self._log_state(r)
                    self._publish_status(r)
            now = time.monotonic()
            self._check_recording(now)
            for r in self.runners:
                if r.status_dirty and now - r.last_status >= STATUS_MIN_GAP:
                    self._publish_status(r)
            if now >= next_status:
                next_status = now + self.dcfg.status_period
                for r in self.runners:
                    self._publish_status(r)
            if now >= next_hb:
                next_hb = now + self.dcfg.heartbeat_period
                self._heartbeat()
            if wd_period and now >= next_wd and not self.stopping.is_set():
                next_wd = now + wd_period
                sdnotify.watchdog()
            if final:
                return

    def _after_run(self, r: DeviceRunner) -> None:
        """What the jitted loop left for Python: counters seen, segments, the history."""
        c, cnt = self.consumer, r.counters
        seen = (r.dev.ring.overruns, int(cnt[C_SEQ_GAPS]), int(cnt[C_SEG_LOST]),
                int(cnt[C_HIST_LOST]))
        if seen != r.seen:
            if seen[2:] != r.seen[2:]:   # Python fell so far behind that the loop's buffers filled
                log.warning("device %s: %d segment report(s) and %d recorded/captured sample(s) "
                            "lost so far: the consumer's Python part was held up", r.name, *seen[2:])
            r.seen = seen
            r.status_dirty = True
        if cnt[C_NSEG]:
            for row in c.take_segments(r.index):
                r.segments += 1
                seg = dict(zip(schema.SEG_COLS, row.tolist()))
                seg["device"] = r.name
                seg["simulated"] = r.info.simulated
                self.pub.json(r.name, wire.SEGMENT, seg, time.monotonic_ns())
        if cnt[C_HIST_N]:
            self._take_history(r)

    def _take_history(self, r: DeviceRunner) -> None:
        raw, meta, state = self.consumer.take_history(r.index)
        block = Block.of(raw, meta)
        if self.recorder is not None:
            # every raw sample as received; the writer's own thread does the disk I/O
            self.recorder.write_block(r.name, block)
        if r.capture is not None and r.capture.feed(block.data[:, schema.IN_GYR], state):
            self._capture_finished(r)

    def keep_history(self) -> None:
        """The jitted loop keeps raw rows and state for Python while recording or capturing."""
        for r in self.runners:
            self.consumer.keep_history(r.index, self.recorder is not None or r.capture is not None)

    def _capture_finished(self, r: DeviceRunner) -> None:
        c = r.capture
        if c.state == "done":
            r.bias = c.result
            r.core.set_runtime_gyro_bias(r.bias)
            log.info("device %s: gyro bias captured over %d samples: %s rad/s", r.name, c.n,
                     np.array2string(r.bias, precision=6))
        else:
            log.warning("device %s: gyro bias capture failed: %s", r.name, c.message)
        r.last_capture = c.to_dict()
        r.capture = None
        r.status_dirty = True
        self.keep_history()

    def _log_state(self, r: DeviceRunner) -> None:
        st = r.dev.status
        level = logging.WARNING if st.state in ("disconnected", "error") else logging.INFO
        log.log(level, "device %s: %s%s", r.name, st.state, f": {st.message}" if st.message else "")

    def _publish_status(self, r: DeviceRunner) -> None:
        r.status_dirty = False
        r.last_status = time.monotonic()
        self.pub.json(r.name, wire.STATUS, self.device_status(r), time.monotonic_ns())

    def device_status(self, r: DeviceRunner) -> dict:
        """The status message of a device (docs/protocol.md, "status")."""
        return {**r.status(), "recording": self.record_path, "recording_error": self.record_error}

    def _heartbeat(self) -> None:
        self.clock = clock.measure()   # NTP slews the real-time clock: every header follows it
        self.pub.set_utc_offset(self.clock.offset_ns)
        self.pub.json(wire.HEARTBEAT_DEVICE, wire.HEARTBEAT, {
            "version": __version__, "protocol": wire.PROTOCOL_VERSION,
            "uptime_s": round(time.monotonic() - self.started, 3), "wall_time": time.time(),
            "clock": self.clock.to_dict(),
            "devices": {r.name: r.dev.status.state for r in self.runners},
            "simulated": {r.name: r.info.simulated for r in self.runners},
            "recording": self.record_path, "recording_error": self.record_error,
            "publisher": self.pub.counters(),
        }, time.monotonic_ns())

    # ------------------------------------------------------------- recording
    def record_start(self, path: str, lease_s: float | None = None) -> dict:
        """Record every raw sample to ``path``; with ``lease_s`` the recording ends by
        itself unless ``record_renew`` comes within that many seconds (its client died)."""
        if self.recorder is not None:
            raise ImudError(f"already recording to {self.record_path}")
        # each device's core as it is now, between two blocks: the first recorded sample is
        # the next it takes, so a replay from this state gives the live states (docs/recording.md)
        infos = {r.name: {**dataclasses.asdict(r.info), "core_start": export_core_state(r.core)}
                 for r in self.runners}
        self.clock = clock.measure()
        try:
            self.recorder = RecordingWriter(path, infos, header={"clock": self.clock.to_dict()},
                                            on_error=self._recording_failed)
        except OSError as exc:
            raise ImudError(f"cannot record to {path}: {exc.strerror}") from None
        self.record_path = str(path)
        self.record_error = self._record_ended = self._record_failure = None
        self._lease_s = lease_s
        self._lease_until = time.monotonic() + (lease_s or 0.0)
        self.keep_history()
        self._status_changed()
        log.info("recording to %s%s", path, f" (lease {lease_s:g} s)" if lease_s else "")
        return {"path": self.record_path, "lease_s": lease_s}

    def record_renew(self) -> dict:
        if self.recorder is None:
            raise ImudError(self._not_recording())
        if self._lease_s:
            self._lease_until = time.monotonic() + self._lease_s
        return {"path": self.record_path, "lease_s": self._lease_s}

    def _not_recording(self) -> str:
        return f"not recording (the last one ended: {self.record_error})" if self.record_error \
            else "not recording"

    def _recording_failed(self, text: str) -> None:   # the writer's flush thread
        self._record_failure = text
        self.wake.alert()

    def _check_recording(self, now: float) -> None:
        """End the recording at once on a write error or an expired lease (consumer thread)."""
        if self.recorder is None:
            return
        if self._record_failure is not None:
            self._end_recording(self._record_failure, logging.ERROR)
        elif self._lease_s and now > self._lease_until:
            self._end_recording(f"lease of {self._lease_s:g} s not renewed: the client that "
                                "started it is gone", logging.WARNING)

    def _end_recording(self, reason: str, level: int) -> None:
        reply = self.record_stop()
        self.record_error = reason
        self._record_ended = {**reply, "ended": reason}
        log.log(level, "recording to %s ended: %s (%s)", reply["path"], reason,
                ", ".join(f"{name} {n} samples" for name, n in reply["summary"]["samples"].items()))
        self._status_changed()

    def _status_changed(self) -> None:
        for r in self.runners:
            r.status_dirty = True

    def record_stop(self) -> dict:
        if self.recorder is None:
            if self._record_ended is not None:   # it ended by itself: the client gets its summary
                reply, self._record_ended = self._record_ended, None
                return reply
            raise ImudError("not recording")
        for r in self.runners:   # what the jitted loop kept since the last look
            self._take_history(r)
        rec, path = self.recorder, self.record_path
        self.recorder, self.record_path = None, None
        self.keep_history()
        summary = rec.close()
        self._status_changed()
        log.info("recording to %s stopped", path)
        return {"path": path, "summary": plain(summary)}

    # ------------------------------------------------------------- control
    def handle(self, req: dict) -> dict:
        """Run one control command (consumer thread); see docs/protocol.md."""
        return commands.handle(self, req)
