"""How long this process has been running (for ``total_seconds`` of ``folifarm solve``).

On Linux the process's start time comes from ``/proc/self/stat`` (clock ticks since boot,
compared with ``CLOCK_BOOTTIME``), so interpreter start-up and imports are included;
elsewhere the fallback is the time since this module was first imported.
"""

from __future__ import annotations

import os
import time

_T_IMPORT = time.perf_counter()


def process_seconds() -> float:
    """Seconds since this process started (s, wall clock; 10 ms resolution on Linux)."""
    try:
        with open("/proc/self/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        start = int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22: starttime
        age = time.clock_gettime(time.CLOCK_BOOTTIME) - start
        if age >= 0.0:
            return age
    except (OSError, ValueError, IndexError, AttributeError):
        pass
    return time.perf_counter() - _T_IMPORT
