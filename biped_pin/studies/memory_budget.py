"""The memory budget of a sweep: refuse a spec with more points than the machine can hold, before
anything of that size is built."""

from __future__ import annotations

import os

#: Memory a sweep holds per point while it runs [bytes]: rows, journal index, schedule and
#: the tables rewritten from them (measured: 5.8 kB a point, the peak resident memory of a
#: serial 40,000-point sweep minus a 10,000-point one, rows as long as a gait point's; with margin).
BYTES_PER_POINT = 8 * 1024


def available_memory() -> int | None:
    """Memory the system can give this process now [bytes] (``MemAvailable``), or None when unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def memory_violation(count: int, memory: int | None) -> str | None:
    """Why ``count`` points do not fit in ``memory`` bytes (with the remedy), or None when they do."""
    if memory is None or count * BYTES_PER_POINT <= memory:
        return None
    return (
        f"{count} points need about {count * BYTES_PER_POINT / 2**30:.3g} GiB ({BYTES_PER_POINT // 1024} KiB a point) "
        f"and {memory / 2**30:.3g} GiB is available, room for {memory // BYTES_PER_POINT} points; "
        "split the spec into smaller sweeps or coarsen the grid"
    )
