"""Independent work over both cores: forked workers, results in order.

`pmap(fn, items)` is ``[fn(x) for x in items]``, computed by forked worker
processes when that can help: fork available, more than one core, enough items,
and not already inside a daemonic worker (`run` plans a second strategy in one,
which may not have children). The workers inherit ``fn`` and ``items`` (the
planning context is large and read-only); only the results travel back, pickled.
Each item is computed by the same code on the same inputs, so the result is the
same, to the bit, as the serial loop (tests/test_toolpath.py checks a plan both
ways; tests/test_simulate.py the cut simulation split by blades).
"""

from __future__ import annotations

import multiprocessing as mp
import os

#: fewest items worth forking for (by default)
MIN_ITEMS = 6

_WORK = None


def _call(i: int):
    fn, items = _WORK
    return fn(items[i])


def workers() -> int:
    """Worker processes `pmap` uses here (1: serial)."""
    if os.environ.get("SCULPTCAM_SERIAL"):
        return 1
    if "fork" not in mp.get_all_start_methods() or mp.current_process().daemon:
        return 1
    return max(1, min(2, os.cpu_count() or 1))


def pmap(fn, items, min_items: int = MIN_ITEMS) -> list:
    """``[fn(x) for x in items]``, over forked workers where that helps (module docstring)."""
    global _WORK
    items = list(items)
    n = workers()
    if n < 2 or len(items) < min_items:
        return [fn(x) for x in items]
    _WORK = (fn, items)
    try:
        with mp.get_context("fork").Pool(n) as pool:
            return pool.map(_call, range(len(items)), chunksize=1)
    finally:
        _WORK = None
