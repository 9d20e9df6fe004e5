"""One sweep run, in whichever process runs it (the sweep's own, a pool worker, a Dask worker).

The sweep builds every run's :class:`~auvcosim.orchestrator.cosim.system.System` and
:class:`~auvcosim.orchestrator.cosim.system.Experiment` when it checks the runs; a task carries them, and
what comes back is the run's status and the recorded columns its J indices are computed from -- the sweep
computes the indices itself. So a worker imports this module, the co-simulation core and fmpy, and not the
mission layer, the models or the other DOF set's code (a fresh worker started ~70 ms sooner).
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

from auvcosim.orchestrator.cosim.system import Experiment, System
from auvcosim.orchestrator.cosim.watchdog import run_maybe_watched

__all__ = ["SweepTask", "run_task", "one_line"]


@dataclass(frozen=True)
class SweepTask:
    index: int
    system: System
    experiment: Experiment
    columns: dict                   # {signal: 'instance.variable'}: the recorded columns sent back
    fmus: dict                      # the project's FMUs, name -> path (built by the sweep's process)
    exit_code: int | None = None    # test hook: the worker calls os._exit(exit_code) instead of running
    step_timeout: float | None = None   # s: the run watched (a hung FMU costs only this run)


_RUN_LOCK = threading.Lock()        # one co-simulation at a time per process (Dask worker threads)
_WORKER_FMUS: dict = {}


def _local_system(task: SweepTask) -> System:
    """The task's system, its project FMUs replaced by a private build where this process does not see the
    sweep's files (e.g. a remote Dask worker)."""
    if all(Path(c.fmu).is_file() for c in task.system.components):
        return task.system
    if not _WORKER_FMUS:
        import tempfile

        from .auv_system import ensure_fmus   # only here: the builder and the mission layer

        _WORKER_FMUS.update(ensure_fmus(Path(tempfile.gettempdir()) / f"auvcosim-worker-fmus-{os.getpid()}"))
    names = {str(p): name for name, p in task.fmus.items()}
    comps = tuple(replace(c, fmu=str(_WORKER_FMUS[names[str(c.fmu)]]))
                  if str(c.fmu) in names and not Path(c.fmu).is_file() else c for c in task.system.components)
    return replace(task.system, components=comps)


def run_task(task: SweepTask) -> dict:
    """Run one task; never raises. Returns {index, status, error, signals, wall_s}: ``signals`` holds ``t``
    and the task's columns that were recorded (absent when the run could not start); ``wall_s`` the run's
    wall time here (the bench's measure of how runs side by side slow each other)."""
    if task.exit_code is not None:
        os._exit(task.exit_code)
    out = {"index": task.index, "status": "failed", "error": ""}
    try:
        with _RUN_LOCK:
            t0 = time.perf_counter()
            res = run_maybe_watched(_local_system(task), task.experiment, task.step_timeout)
            out["wall_s"] = time.perf_counter() - t0
        out["status"] = res.status
        out["error"] = "" if res.error is None else one_line(res.error)
        recorded = set(res.names)
        out["signals"] = {"t": res.time, **{n: res[k] for n, k in task.columns.items() if k in recorded}}
    except Exception as exc:  # noqa: BLE001 -- a failing run is a row of the table, not the end of the sweep
        out["status"], out["error"] = "failed", one_line(f"{type(exc).__name__}: {exc}")
    return out


def one_line(err) -> str:
    """The first line of an error: its message (FMU log lines are left to a single run's report)."""
    return str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
