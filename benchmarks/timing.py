"""Interleaved timing of several variants: medians and ratios."""

from __future__ import annotations

import statistics
import time
from typing import Callable, Dict


def compare(variants: Dict[str, Callable[[], object]], repeats: int = 7) -> Dict[str, float]:
    """Median seconds per call of each variant, measured round-robin."""
    for fn in variants.values():      # warm-up: imports, allocator, caches
        fn()
    samples = {name: [] for name in variants}
    for _ in range(repeats):
        for name, fn in variants.items():
            start = time.perf_counter()
            fn()
            samples[name].append(time.perf_counter() - start)
    return {name: statistics.median(values) for name, values in samples.items()}


def report(title: str, medians: Dict[str, float], baseline: str) -> None:
    print(title)
    for name, seconds in medians.items():
        ratio = medians[baseline] / seconds
        print(f'  {name:<28} {seconds * 1000:10.2f} ms   {ratio:6.2f}x vs {baseline}')
