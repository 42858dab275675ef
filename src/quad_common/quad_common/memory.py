"""A process's memory as the kernel counts it (Linux ``/proc``); imports nothing heavy, so a
benchmark's wrapper can use it without loading rclpy into the process it measures."""

from __future__ import annotations

import resource
import sys

__all__ = ["peak_rss_mib", "status_kib"]


def status_kib(key: str, pid: int | str = "self") -> int | None:
    """A ``kB`` field of ``/proc/<pid>/status`` (``VmHWM``, ``VmRSS``, ...), KiB; None when the
    file or the field is not there (another OS, a process that has exited)."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return None


def peak_rss_mib() -> float:
    """This program's peak resident memory so far, MiB: ``VmHWM`` of ``/proc/self/status``.

    Not ``getrusage``'s ``ru_maxrss``: Linux carries it across ``exec``, so a node forked from
    a 100 MiB launcher would report at least 100 MiB whatever it used itself. Elsewhere than
    Linux, ``ru_maxrss`` all the same (KiB on Linux and BSD, bytes on macOS)."""
    hwm = status_kib("VmHWM")
    if hwm is not None:
        return hwm / 1024.0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024.0
