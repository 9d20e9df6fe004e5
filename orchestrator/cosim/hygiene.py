"""Keeping the host process sound while FMUs run in it: BLAS threads and sys.path."""
from __future__ import annotations

import contextlib
import os
import sys


_BLAS: list = []   # [(len(sys.modules) when scanned, threadpoolctl.ThreadpoolController)]


def single_threaded_blas():
    """Limit BLAS thread pools to one thread for the run: FMU matrices are tiny, and OpenBLAS worker
    threads contending with the embedded interpreter made scipy's expm 50x slower (measured:
    a 400 s mission 5.9 s wall with the default pool, 2.1 s with one thread, logging on).

    The scan of the process's loaded libraries (~0.9 ms) is kept and made again only when modules
    were imported since (a new BLAS library comes with an import: numpy, scipy, an FMU's own)."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        return contextlib.nullcontext()
    if not _BLAS or _BLAS[0][0] != len(sys.modules):
        _BLAS[:] = [(len(sys.modules), ThreadpoolController())]
    return _BLAS[0][1].limit(limits=1, user_api="blas")


def fmu_paths_last(added=(), scan: bool = True) -> None:
    """Move FMU ``resources`` folders on sys.path (and the entries in ``added``) to its end, order
    kept, no duplicates.

    pythonfmu 0.7.0 inserts an FMU's ``resources`` folder at the *front* of sys.path at every
    fmi2Instantiate (again if it is already there) and never removes it. A plain pythonfmu FMU ships
    its own copy of the ``pythonfmu`` package and a top-level ``slave`` module there, so from then on
    an import of ``pythonfmu`` (or of any name the FMU ships) in this process -- and in every process
    it spawns, which inherits sys.path -- could load the FMU's copy instead of the installed package.
    At the end the entries still serve the FMU's own late imports of names nothing else provides,
    and shadow nothing. The master calls it after every fmi2Instantiate (``added``: what the call put
    on sys.path; ``scan=False`` after the first of a run: that one's scan has put every other FMU folder
    last); the process pool and the watchdog before starting a child and in the child."""
    extra = set(added)
    moved = [p for p in sys.path
             if p in extra or (scan and p and os.path.isfile(os.path.join(p, "slavemodule.txt")))]
    if not moved:
        return
    seen: set = set()
    kept = [p for p in sys.path if p not in moved and not (p in seen or seen.add(p))]
    sys.path[:] = kept + [p for p in moved if not (p in seen or seen.add(p))]
