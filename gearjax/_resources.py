"""Machine resources, read before large allocations (requests that cannot fit are refused)."""
from __future__ import annotations

import os

__all__ = ["available_memory_bytes"]


def available_memory_bytes() -> int:
    """MemAvailable of /proc/meminfo (fallback: os.sysconf; 4 GiB if unknown)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 4 << 30
