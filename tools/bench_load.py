"""The machine's load while a benchmark ran (Linux /proc/stat), shared by the benchmarks."""

from __future__ import annotations

import os


def cpu_busy() -> tuple[float, float] | None:
    """(busy, total) jiffies of all CPUs from /proc/stat (Linux), to report the machine's load."""
    try:
        with open("/proc/stat") as f:
            fields = [float(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0.0)
    return sum(fields) - idle, sum(fields)


def load_since(start: tuple[float, float] | None) -> str:
    """How busy the machine was since ``start`` (a :func:`cpu_busy` reading), as text."""
    end = cpu_busy()
    if start is None or end is None or end[1] <= start[1]:
        return "machine load unknown"
    return f"machine busy {100.0 * (end[0] - start[0]) / (end[1] - start[1]):.0f} % of {os.cpu_count()} CPUs"
