"""The node's CPU priority: a niceness for every thread of the process.

On a robot computer other processes compete for the cores (planners,
perception, logging, a build). Under Linux's fair scheduler a process at
niceness -5 gets about three times the CPU share of one at 0 when both are
runnable, so the prediction cycle waits less behind background work; it
stays below any real-time (SCHED_FIFO / RR) thread, e.g. a robot's
controllers. Raising priority needs root or CAP_SYS_NICE; without it the
process keeps the niceness it was started with.

Linux keeps a niceness per thread (``setpriority`` on a thread id), and a
new thread inherits its creator's; the middleware starts its threads before
the node exists, so every thread of the process is set, not just the
calling one.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import List


def _threads() -> List[int]:
    tasks = Path('/proc/self/task')
    try:
        return sorted(int(p.name) for p in tasks.iterdir())
    except (OSError, ValueError):
        return [0]          # no /proc: the calling thread (0 = this process / thread)


def current_nice() -> int:
    return os.getpriority(os.PRIO_PROCESS, 0)


def set_process_nice(nice: int) -> str:
    """Set ``nice`` (-20..19) on every thread of this process, unless it was
    started at another niceness than 0 (an integrator's ``nice`` or ``chrt`` is
    kept). Returns one line saying what happened; never raises for lack of
    permission."""
    nice = int(nice)
    if not -20 <= nice <= 19:
        raise ValueError(f'nice must be in -20..19, got {nice}')
    started = current_nice()
    if started != 0:
        return f'niceness {started} kept (the process was started at it)'
    if nice == 0:
        return 'niceness 0 (unchanged)'
    refused = 0
    threads = _threads()
    for tid in threads:
        try:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
        except PermissionError:
            refused += 1
        except ProcessLookupError:   # a thread that ended meanwhile
            continue
    if refused:
        return (f'niceness {nice} refused for {refused} of {len(threads)} threads (needs root '
                'or CAP_SYS_NICE); running at niceness 0')
    return f'niceness {nice} set for {len(threads)} threads'
