"""The daemon's OS threads: the CPU they run on (their names: imud.native.name_os_thread)."""

from __future__ import annotations

import logging
import os

from imud.errors import ConfigError

log = logging.getLogger("imud.daemon")

def pin_to_cpu(cpu: int | None, where: str = "daemon.cpu") -> int | None:
    """Run every thread of this process, and those it starts later, on one CPU.

    ``cpu`` -1 is the last CPU the process may use (all of them, unless
    systemd's CPUAffinity= or taskset narrowed the set); None leaves the
    placement to the scheduler. Returns the CPU, or None if not pinned.
    """
    if cpu is None or not hasattr(os, "sched_setaffinity"):
        return None
    allowed = sorted(os.sched_getaffinity(0))
    if cpu == -1:
        cpu = allowed[-1]
    elif cpu not in allowed:
        raise ConfigError(f"{where}: CPU {cpu} is not one this process may use "
                          f"({', '.join(map(str, allowed))})")
    try:
        os.sched_setaffinity(0, {cpu})
    except OSError as exc:   # e.g. a seccomp filter without sched_setaffinity: run anyway
        log.warning("%s: cannot move to CPU %d (%s); the scheduler places the threads",
                    where, cpu, exc.strerror)
        return None
    threads_on({cpu})
    log.info("all threads on CPU %d (daemon.cpu)", cpu)
    return cpu


def threads_on(cpus: set[int]) -> None:
    """Every thread of this process on ``cpus``; threads started later inherit the mask."""
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), cpus)
        except OSError:   # gone meanwhile
            pass
