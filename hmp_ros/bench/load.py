"""The loaded goal cycles: beside one competing CPU-bound process, interleaved.

A robot's computer runs other processes, so the bench times the goal cycles
again with one CPU-bound process beside them. The machine's speed drifts over
minutes (a slow spell can last one phase of the bench), so a loaded phase
run after the unloaded one compares two moments as well as two loads. Here
the two alternate clip by clip: clip k unloaded and loaded, one right after
the other, and which of the two goes first alternates with k, so that a
drift over a clip's pair tilts neither. The competing process runs during
each loaded clip only and is stopped before the next unloaded one.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from typing import Callable, List, Optional, Sequence, Tuple

from .cycles import GoalRun, goal_cycles


class CompetingProcess:
    """One CPU-bound process (a Python busy loop) for the lifetime of a ``with`` block."""

    CODE = 'while True: pass'

    def __init__(self, settle_s: float = 0.3):
        self.settle_s = settle_s
        self.process: Optional[subprocess.Popen] = None

    def __enter__(self) -> 'CompetingProcess':
        self.process = subprocess.Popen([sys.executable, '-c', self.CODE],
                                        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL)
        time.sleep(self.settle_s)
        if self.process.poll() is not None:
            raise RuntimeError('the competing process exited at once')
        return self

    def __exit__(self, *exc) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
        if self.process is not None:
            self.process.wait(timeout=10)

    @property
    def pid(self) -> Optional[int]:
        return None if self.process is None else self.process.pid


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a live process (Linux ``/proc``)."""
    fields = open(f'/proc/{pid}/stat').read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def goal_cycles_beside_load(predictor, clips: Sequence, config, max_cycles: int, horizon: int,
                            reference_every: int = 0,
                            progress: Callable[[str], None] = lambda message: None,
                            settle_s: float = 0.3) -> Tuple[GoalRun, GoalRun, List[dict]]:
    """:func:`~.cycles.goal_cycles` over ``clips``, unloaded and loaded, clip by clip.

    Returns (unloaded run, loaded run, one record per loaded clip: the competing
    process's pid, the CPU seconds it used while that clip ran and the clip's
    wall seconds). The unloaded run keeps every ``reference_every``-th cycle's problem, as one
    :func:`~.cycles.goal_cycles` call over all clips would; the loaded run
    keeps none.
    """
    per_clip = max(1, math.ceil(max_cycles / max(1, len(clips))))
    unloaded, loaded = GoalRun(), GoalRun()
    competitors: List[dict] = []
    for k, clip in enumerate(clips):
        def plain():
            unloaded.extend(goal_cycles(predictor, [clip], config, per_clip, horizon, reference_every,
                                        label=f'goal (clip {k + 1}/{len(clips)})',
                                        progress=progress, first_count=len(unloaded.cycle_ms)))

        def beside_load():
            with CompetingProcess(settle_s) as competitor:
                before, started = cpu_seconds(competitor.pid), time.perf_counter()
                loaded.extend(goal_cycles(predictor, [clip], config, per_clip, horizon, 0,
                                          label=f'loaded goal (clip {k + 1}/{len(clips)})',
                                          progress=progress))
                competitors.append({'pid': competitor.pid,
                                    'cpu_s': cpu_seconds(competitor.pid) - before,
                                    'wall_s': time.perf_counter() - started})

        for phase in ((plain, beside_load) if k % 2 == 0 else (beside_load, plain)):
            phase()
    return unloaded, loaded, competitors
