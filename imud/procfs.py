"""A process's memory and CPU time as Linux's /proc tells them, for a pid or "self".

Imports nothing of imud: the daemon reports its own figures with it (the status
command, the ready line), and tests and tools read a child's.
"""

from __future__ import annotations

import os

CLK_TCK = os.sysconf("SC_CLK_TCK")
MEMORY_KEYS = ("VmRSS", "VmHWM", "RssAnon", "RssFile")


def memory_mib(pid: int | str = "self") -> dict[str, float]:
    """Resident memory of process ``pid`` in MiB from /proc/PID/status: VmRSS (all of
    it), VmHWM (its peak), RssAnon (heap, arrays, compiled code), RssFile (libraries;
    the kernel can drop these pages).

    A key the kernel does not report is absent, and the dict is empty when the process
    is gone: ``memory_mib(pid).get("VmRSS", math.nan)``.
    """
    out = {}
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key in MEMORY_KEYS:
                    out[key] = int(value.split()[0]) / 1024
    except OSError:
        pass
    return out


def mapped_memory_mib(pid: int | str = "self") -> dict[str, float]:
    """VmRSS, RssAnon and RssFile as in :func:`memory_mib`, summed over the mappings of
    /proc/PID/smaps: a few ms instead of a few us. Natively the same figures; under
    qemu-user those of the emulated program's own mappings, without the emulator's.
    Empty when the process is gone.
    """
    rss = anon = 0
    try:
        with open(f"/proc/{pid}/smaps") as f:
            for line in f:
                if line.startswith("Rss:"):
                    rss += int(line.split()[1])
                elif line.startswith("Anonymous:"):
                    anon += int(line.split()[1])
    except OSError:
        return {}
    return {"VmRSS": rss / 1024, "RssAnon": anon / 1024, "RssFile": (rss - anon) / 1024}


def cpu_seconds(pid: int | str = "self", thread: int | str | None = None) -> float:
    """CPU time of process ``pid`` (of its thread ``thread`` if given) in seconds,
    user and system (utime + stime of /proc/PID[/task/TID]/stat); OSError when it
    is gone."""
    path = f"/proc/{pid}/stat" if thread is None else f"/proc/{pid}/task/{thread}/stat"
    with open(path) as f:
        # the name in parentheses may hold spaces and ")": count the fields after the last
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK   # fields 14 and 15 of proc(5)
