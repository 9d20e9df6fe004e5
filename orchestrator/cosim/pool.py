"""A process pool for co-simulation tasks that survives a worker dying (a crash in native FMU code)."""
from __future__ import annotations

import multiprocessing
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
                return
            conn.send(run(task))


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
