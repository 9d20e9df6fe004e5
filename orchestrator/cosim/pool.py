"""A process pool for co-simulation tasks that survives a worker dying (a crash in native FMU code)."""
from __future__ import annotations

import atexit
import contextlib
import multiprocessing
import os
import sys
import threading
import types
from multiprocessing.connection import wait
from typing import Callable

from .extraction import reuse_extractions
from .hygiene import fmu_paths_last


def _worker_main(conn, run) -> None:
    """A pool worker: receive tasks, send ``run(task)``, until it receives None. It runs nothing but
    co-simulations, so it extracts each FMU once (:func:`.extraction.reuse_extractions`)."""
    fmu_paths_last()
    with reuse_extractions():
        while True:
            task = conn.recv()
            if task is None:
                break
            conn.send(run(task))
    # Done: leave without the interpreter's teardown (unloading numpy, scipy, fmpy and the FMUs'
    # modules took ~0.1 s of CPU per worker, paid at the end of every pool). The exit functions
    # registered in this process (e.g. removing a private extraction folder) still run; the worker
    # started no processes of its own.
    conn.close()
    run_exit_functions = getattr(atexit, "_run_exitfuncs", None)
    if run_exit_functions is not None:
        run_exit_functions()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    os._exit(0)


_START_LOCK = threading.Lock()


@contextlib.contextmanager
def _without_main_script(run: Callable, start_method: str):
    """While a worker starts: a ``spawn`` (or ``forkserver``) child does not re-run this process's main
    script. multiprocessing re-imports the parent's ``__main__`` in every such child so that functions
    defined there can be unpickled; ``run`` lives in a module, so the child needs nothing from the
    script -- and the ``auv-cosim`` console script imports the whole command line (every study, the
    FMU builder, scipy.stats): 0.6 s of CPU per worker, the largest part of its start-up. The main
    module is hidden from multiprocessing only while ``Process.start`` writes the child's preparation
    data (a few ms, under a lock); a ``run`` defined in ``__main__`` keeps the usual behaviour."""
    main = sys.modules.get("__main__")
    if (start_method == "fork" or getattr(run, "__module__", "__main__") == "__main__" or main is None
            or getattr(main, "__file__", None) is None):
        yield
        return
    with _START_LOCK:
        sys.modules["__main__"] = types.ModuleType("__main__")
        try:
            yield
        finally:
            sys.modules["__main__"] = main


def run_pool(tasks, on_row: Callable, workers: int, run: Callable, died: Callable,
             start_method: str = "spawn") -> None:
    """A small process pool that survives its workers: one task per worker at a time, so a worker
    that dies is charged exactly with the task it was doing, and a fresh worker takes its place.

    ``run(task)`` (a module-level function: ``spawn`` imports it) must not raise; ``died(task, process)``
    makes the result reported for a task whose worker died. Both results go to ``on_row`` as they
    arrive. The sweep (``auv/sweep.py``) and the reproduction (``study/reproduce.py``) use it."""
    ctx = multiprocessing.get_context(start_method)
    queue = list(reversed(tasks))
    busy = {}  # conn -> (process, task)

    def start():
        fmu_paths_last()          # the child starts with this process's sys.path: FMU folders last
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_worker_main, args=(child, run), daemon=True)
        with _without_main_script(run, start_method):
            proc.start()
        child.close()
        return parent, proc

    idle = [start() for _ in range(min(workers, len(tasks)))]
    try:
        while queue or busy:
            while queue and idle:
                conn, proc = idle.pop()
                task = queue.pop()
                try:
                    conn.send(task)
                except (BrokenPipeError, OSError):
                    on_row(died(task, proc))
                    idle.append(start())
                    continue
                busy[conn] = (proc, task)
            if not busy:
                continue
            ready = wait(list(busy) + [p.sentinel for p, _ in busy.values()])
            for conn in list(busy):
                proc, task = busy[conn]
                if conn in ready:
                    try:
                        row = conn.recv()
                    except (EOFError, OSError):
                        pass
                    else:                 # on_row's own errors are not a worker's death
                        del busy[conn]
                        idle.append((conn, proc))
                        on_row(row)
                        continue
                elif proc.sentinel not in ready:
                    continue
                if conn.poll():   # the result arrived before the process ended
                    try:
                        row = conn.recv()
                    except (EOFError, OSError):
                        pass
                    else:
                        del busy[conn]
                        idle.append(start())
                        on_row(row)
                        continue
                proc.join(timeout=5)
                on_row(died(task, proc))
                del busy[conn]
                conn.close()
                if queue:
                    idle.append(start())
    finally:
        for conn, proc in idle + [(c, p) for c, (p, _) in busy.items()]:
            try:
                conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        for conn, proc in idle + [(c, p) for c, (p, _) in busy.items()]:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
                proc.join()
            conn.close()
