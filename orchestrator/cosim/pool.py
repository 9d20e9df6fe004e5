"""A process pool for co-simulation tasks that survives a worker dying (a crash in native FMU code)."""
from __future__ import annotations

import atexit
import collections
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
    """While a worker starts: a ``spawn`` child does not re-run this process's main script.
    multiprocessing re-imports the parent's ``__main__`` in every such child so that functions defined
    there can be unpickled; ``run`` lives in a module, so the child needs nothing from the script -- and the ``auv-cosim`` console script imports the whole command line (every study, the
    FMU builder, scipy.stats): 0.6 s of CPU per worker, the largest part of its start-up. The main
    module is hidden from multiprocessing only while ``Process.start`` writes the child's preparation
    data (a few ms, under a lock); a ``run`` defined in ``__main__`` keeps the usual behaviour."""
    main = sys.modules.get("__main__")
    if (start_method != "spawn" or getattr(run, "__module__", "__main__") == "__main__" or main is None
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
    """A small process pool that survives its workers: each worker runs one task at a time, so a worker
    that dies is charged exactly with the task it was doing, and a fresh worker takes its place.

    While more tasks wait than there are workers, each worker also holds the next task in its pipe, so
    it starts it the moment it sends a result instead of waiting for this process (which may be busy
    with work of its own: the reproduction draws figures meanwhile); a worker that dies gives that
    task back to the queue. The last tasks are handed out one at a time, to whichever worker is free.

    ``run(task)`` (a module-level function: ``spawn`` imports it) must not raise; ``died(task, process)``
    makes the result reported for a task whose worker died. Both results go to ``on_row`` as they
    arrive. The sweep (``auv/sweep.py``) and the reproduction (``study/reproduce.py``) use it."""
    ctx = multiprocessing.get_context(start_method)
    queue = collections.deque(tasks)
    live = {}  # conn -> (process, deque of the tasks sent to it, the one it is running first)

    def start():
        fmu_paths_last()          # the child starts with this process's sys.path: FMU folders last
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_worker_main, args=(child, run), daemon=True)
        with _without_main_script(run, start_method):
            proc.start()
        child.close()
        live[parent] = (proc, collections.deque())
        return parent

    def feed(conn) -> None:
        proc, sent = live[conn]
        while queue and (not sent or (len(sent) < 2 and len(queue) > len(live))):
            task = queue.popleft()
            try:
                conn.send(task)
            except (BrokenPipeError, OSError):
                if sent:                  # it died: charged with sent[0] when its end is seen
                    queue.appendleft(task)
                    return
                lost(conn, task)
                return
            sent.append(task)

    def lost(conn, task) -> None:
        """``conn``'s worker died running ``task``: report it, requeue what was waiting, replace it."""
        proc, sent = live.pop(conn)
        proc.join(timeout=5)
        conn.close()
        queue.extendleft(reversed([t for t in sent if t is not task]))
        if queue:
            feed(start())
        on_row(died(task, proc))

    for _ in range(min(workers, len(queue))):
        start()
    try:
        for conn in list(live):
            if conn in live:
                feed(conn)
        while any(sent for _, sent in live.values()):
            ready = wait(list(live) + [p.sentinel for p, _ in live.values()])
            for conn in list(live):
                if conn not in live:
                    continue
                proc, sent = live[conn]
                ended = proc.sentinel in ready
                if conn not in ready and not ended:
                    continue
                rows = []
                readable = conn in ready
                try:
                    while sent and (readable or conn.poll()):
                        readable = False          # then only what is already in the pipe
                        rows.append(conn.recv())
                        sent.popleft()
                except (EOFError, OSError):
                    ended = True
                if ended and sent:
                    lost(conn, sent[0])
                elif ended:               # it ended after its last result: replace it if needed
                    live.pop(conn)
                    conn.close()
                    proc.join(timeout=5)
                    if queue:
                        feed(start())
                else:
                    feed(conn)
                for row in rows:          # on_row's own errors are not a worker's death
                    on_row(row)
    finally:
        for conn, (proc, _) in live.items():
            try:
                conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        for conn, (proc, _) in live.items():
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
                proc.join()
            conn.close()
