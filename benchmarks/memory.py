"""Peak memory of this process, for the benchmarks' memory targets."""

from __future__ import annotations

import resource


def peak_memory_mb() -> float:
    """This process's peak resident memory (MiB) since it started its program.

    Read from ``VmHWM`` in ``/proc/self/status`` where there is one (Linux): ``ru_maxrss`` also counts
    the parent's peak for a child started by fork and exec (a benchmark's subprocess would report the
    memory of the benchmark that started it). Elsewhere ``ru_maxrss``.
    """
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
