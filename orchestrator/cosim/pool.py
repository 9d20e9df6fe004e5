"""A process pool for co-simulation tasks that survives a worker dying (a crash in native FMU code),
and the one interruption rule of every command that runs many co-simulations.

:func:`run_batch` is what a command calls (``compare``, ``sweep``, ``reproduce``, ``interop``, the
HIL study): the tasks run here (one worker) or on :func:`run_pool`, and

* a SIGINT / SIGTERM is never turned into a failure: in this process the signal only sets the stop
  flag (:func:`.interrupt.stop_on_signals`, which the caller holds), the run in progress stops at its
  next step boundary; a worker (which gets a terminal's Ctrl-C too) has the same flag handler, so a
  signal never raises inside an FMU's code there either;
* the batch stops within a second or two: no new task is started, the workers are asked to stop and
  those that do not exit within :data:`STOP_GRACE` seconds (a hung FMU) are killed;
* the :class:`Batch` holds the rows that finished, the tasks not done, and the signal's name, so the
  command writes a partial table marked "interrupted" and exits 128 + the signal;
* no process is left behind: workers die with this process even when it is killed by SIGKILL
  (``prctl(PR_SET_PDEATHSIG, SIGKILL)``), and with them multiprocessing's resource tracker (it exits
  when the last process holding its pipe is gone).
"""
from __future__ import annotations

import atexit
import collections
import contextlib
import gc
import importlib
import multiprocessing
import os
import signal
import sys
import threading
import time
import types
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from typing import Callable

from .extraction import reuse_extractions
from .hygiene import fmu_paths_last
from .interrupt import STOP, STOP_SIGNALS, install_stop_handlers, stop_on_signals

#: s -- how long interrupted workers may take to finish their step and exit before they are killed
STOP_GRACE = 1.0
#: s -- how often the pool looks at the stop flag while it waits for results
_POLL = 0.1


def die_with_parent(parent_pid: int | None = None) -> None:
    """Linux: the kernel sends SIGKILL to this process when its parent dies, even by SIGKILL. If the
    parent is already gone (it died before this ran), exit at once."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(1)


@contextlib.contextmanager
def signals_blocked():
    """While a child starts, SIGINT and SIGTERM cannot kill it as it imports: blocked in this thread (a
    child started from another thread inherits the mask through fork and exec) and, in the main thread
    (where the mask does not reach the spawned child here), also ignored -- inherited through exec, and
    Python then leaves SIGINT ignored at start-up. The child installs its flag handlers and unblocks
    them. A signal meant for this process meanwhile stays pending (blocked) and reaches its restored
    handler when the block ends."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        handlers = {sig: signal.signal(sig, signal.SIG_IGN) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _worker_main(conn, run, parent_pid=None) -> None:
    """A pool worker: receive tasks, send ``run(task)``, until it receives None, its pipe closes or a
    stop signal came. It runs nothing but co-simulations, so it extracts each FMU once
    (:func:`.extraction.reuse_extractions`).

    ``run`` comes as ``"module:function"`` and is imported only after the signal handlers are in place:
    unpickling the function itself would import its module (the study, scipy, matplotlib: seconds
    under load) before this code runs, a window in which a Ctrl-C killed the worker with a traceback.

    The cyclic garbage collector is off until the first task is done: the imports and the first run's
    FMU loading make ~100 collections that find nothing to free (~40 ms of a worker's start-up); then the
    objects made so far are frozen out of its sight (:func:`gc.freeze`) and it runs as usual."""
    gc.disable()
    install_stop_handlers(force=True)      # a signal sets the flag: the run stops at its next step
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    die_with_parent(parent_pid)
    if isinstance(run, str):
        module, _, name = run.partition(":")
        run = importlib.import_module(module)
        for part in name.split("."):
            run = getattr(run, part)
    fmu_paths_last()
    with stop_on_signals(), reuse_extractions():   # one scope for the worker's life: the flag stays set
        first = True
        while STOP.signal is None:
            try:
                task = conn.recv()
            except (EOFError, OSError):
                break
            if task is None or STOP.signal is not None:
                break
            try:
                conn.send(run(task))
            except (BrokenPipeError, OSError):
                break
            if first:
                first = False
                gc.freeze()
                gc.enable()
    # Done: leave without the interpreter's teardown (unloading numpy, scipy, fmpy and the FMUs'
    # modules took ~0.1 s of CPU per worker, paid at the end of every pool). The exit functions
    # registered in this process (e.g. removing a private extraction folder) still run; the worker
    # started no processes of its own.
    conn.close()
    run_exit_functions = getattr(atexit, "_run_exitfuncs", None)
    if run_exit_functions is not None:
        run_exit_functions()
    _leave_child()


def _leave_child() -> None:
    """The end of a child this module started: its output flushed, then ``os._exit(0)`` (no interpreter
    teardown, no exit-time destructors of the native libraries it loaded)."""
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
             start_method: str = "spawn") -> list:
    """A small process pool that survives its workers: each worker runs one task at a time, so a worker
    that dies is charged exactly with the task it was doing, and a fresh worker takes its place.

    While more tasks wait than there are workers, each worker also holds the next task in its pipe, so
    it starts it the moment it sends a result instead of waiting for this process (which may be busy
    with work of its own: the reproduction draws figures meanwhile); a worker that dies gives that
    task back to the queue. The last tasks are handed out one at a time, to whichever worker is free.

    ``run(task)`` (a module-level function: ``spawn`` imports it) must not raise; ``died(task, process)``
    makes the result reported for a task whose worker died. Both results go to ``on_row`` as they
    arrive. The sweep (``auv/sweep.py``) and the reproduction (``study/reproduce.py``) use it.

    When the stop flag is set (a signal, see :func:`run_batch`), no further task is handed out, the
    workers are stopped (``STOP_GRACE``) and the tasks not done are returned (else ``[]``)."""
    ctx = multiprocessing.get_context(start_method)
    queue = collections.deque(tasks)
    qualname = getattr(run, "__qualname__", "")
    by_name = (f"{run.__module__}:{qualname}" if getattr(run, "__module__", "__main__") != "__main__"
               and qualname and "<" not in qualname else run)
    live = {}  # conn -> (process, deque of the tasks sent to it, the one it is running first)

    def start():
        fmu_paths_last()          # the child starts with this process's sys.path: FMU folders last
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_worker_main, args=(child, by_name, os.getpid()), daemon=True)
        with _without_main_script(run, start_method), signals_blocked():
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

    not_done: list = []
    for _ in range(min(workers, len(queue))):
        start()
    try:
        for conn in list(live):
            if conn in live:
                feed(conn)
        while any(sent for _, sent in live.values()):
            if STOP.signal is not None:
                break
            ready = wait(list(live) + [p.sentinel for p, _ in live.values()], timeout=_POLL)
            if STOP.signal is not None:
                break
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
        if STOP.signal is not None:
            not_done = [t for _, sent in live.values() for t in sent] + list(queue)
            queue.clear()
    finally:
        stopping = STOP.signal is not None or sys.exc_info()[0] is not None
        for conn, (proc, _) in live.items():
            if stopping:                  # the run in progress stops at its next step, then the worker exits
                try:
                    os.kill(proc.pid, signal.SIGTERM)
                except OSError:
                    pass
                conn.close()
                continue
            try:
                conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        deadline = time.monotonic() + (STOP_GRACE if stopping else 10.0)
        for conn, (proc, _) in live.items():
            proc.join(timeout=max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()               # a hung FMU: it cannot stop by itself
                proc.join()
            if not stopping:
                conn.close()
    return not_done


@dataclass
class Batch:
    """What :func:`run_batch` did: ``rows`` in the order they finished, the ``not_done`` tasks (in task
    order) and ``stopped_by``, the signal's name when a signal stopped the batch (else None)."""

    rows: list = field(default_factory=list)
    not_done: list = field(default_factory=list)
    stopped_by: str | None = None

    @property
    def interrupted(self) -> bool:
        return self.stopped_by is not None

    def mark(self, n_tasks: int, not_done: str) -> str:
        """The first line of an interrupted command's partial table: '# interrupted by SIGTERM: 6 of 80 runs
        finished; not done: <not_done>' (``not_done``: the command's own wording of the runs not done)."""
        return f"# interrupted by {self.stopped_by}: {n_tasks - len(self.not_done)} of {n_tasks} runs finished; " \
               f"not done: {not_done}\n"


def worker_count(requested: int | None, n_tasks: int) -> int:
    """Workers for ``n_tasks`` tasks: ``requested`` (default: one per CPU), never more than the tasks, at least 1."""
    return max(1, min(requested or os.cpu_count() or 1, n_tasks))


def run_batch(tasks, run: Callable, died: Callable, workers: int = 1, on_row: Callable | None = None,
              start_method: str = "spawn", index=None, progress: Callable | None = None) -> Batch:
    """Run ``tasks`` under the interruption rule (see the module docstring): here one after the other
    when ``workers <= 1``, else on :func:`run_pool`. ``run`` and ``died`` as for :func:`run_pool`;
    ``on_row(row)`` as results arrive, then ``progress(rows so far, tasks)``. The caller holds :func:`.interrupt.stop_on_signals` (the command
    line does it for every command), so a signal only sets the flag read here.

    A task that was running when the signal came is counted as not done (its run stopped early).
    ``index(task)`` orders ``not_done`` (default: the tasks' order)."""
    tasks = list(tasks)
    batch = Batch()

    def arrived(row) -> None:
        batch.rows.append(row)
        if on_row is not None:
            on_row(row)
        if progress is not None:
            progress(len(batch.rows), len(tasks))

    with stop_on_signals():
        if workers <= 1:
            for k, task in enumerate(tasks):
                if STOP.signal is not None:
                    batch.not_done = tasks[k:]
                    break
                row = run(task)
                if STOP.signal is not None:       # it stopped at a step boundary: not a result
                    batch.not_done = tasks[k:]
                    break
                arrived(row)
        else:
            batch.not_done = run_pool(tasks, arrived, workers, run, died, start_method)
        batch.stopped_by = STOP.signal
    if batch.stopped_by is not None:
        order = {id(t): k for k, t in enumerate(tasks)}
        batch.not_done.sort(key=index or (lambda t: order.get(id(t), 0)))
    return batch


@dataclass
class Isolated:
    """What :func:`run_isolated` gives back. ``status``: 'ok' (``value`` is the function's result),
    'error' (``error``: the exception it raised, re-raised by :meth:`result`), 'timeout' (no progress
    within the step timeout: it was killed), 'interrupted' (a signal: it was killed) or 'died' (it ended
    without an answer: a crash in native code; ``exitcode`` < 0 is the signal that ended it)."""

    status: str
    value: object = None
    error: BaseException | None = None
    exitcode: int | None = None
    wall_s: float = 0.0
    note: str = ""

    def result(self):
        """The value, or the function's own exception, or a :class:`~.errors.CosimError` saying what ended it."""
        from .errors import CosimError

        if self.status == "ok":
            return self.value
        if self.status == "error" and self.error is not None:
            raise self.error
        raise CosimError(self.note)


def _cpu_seconds(pid: int) -> float | None:
    """CPU time (user + system, s) used so far by ``pid`` and every process below it; None once it is gone."""
    tick = os.sysconf("SC_CLK_TCK")
    total, todo, seen = 0.0, [pid], set()
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        try:
            fields = open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick          # utime, stime
            for task in os.listdir(f"/proc/{p}/task"):
                todo += [int(c) for c in open(f"/proc/{p}/task/{task}/children").read().split()]
        except (OSError, IndexError, ValueError):
            if p == pid:
                return None
    return total


def _isolated_main(conn, func, parent_pid: int, tmpdir) -> None:
    """The child of :func:`run_isolated`: its own process group (a terminal's Ctrl-C reaches the parent
    only, which decides), dies with the parent, temporary files under ``tmpdir``; it sends
    ("ok", value) or ("error", exception) and leaves without the interpreter's teardown (the native
    libraries it loaded are never unloaded: their exit-time destructors do not run)."""
    try:
        os.setpgid(0, 0)
    except OSError:
        pass
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    die_with_parent(parent_pid)
    if tmpdir is not None:
        import tempfile

        os.environ["TMPDIR"] = tempfile.tempdir = str(tmpdir)
    try:
        message = ("ok", func())
    except BaseException as exc:  # noqa: BLE001 -- the parent reports it
        message = ("error", exc)
    try:
        conn.send(message)
    except Exception:  # noqa: BLE001 -- an unpicklable value or exception: its text
        try:
            conn.send(("error", RuntimeError(f"{type(message[1]).__name__}: {message[1]}"[:2000])))
        except Exception:  # noqa: BLE001
            pass
    conn.close()
    _leave_child()


def _kill_group(proc) -> None:
    for kill in (os.killpg, os.kill):
        try:
            kill(proc.pid, signal.SIGKILL)
        except OSError:
            pass
    proc.join()


def run_isolated(func: Callable, step_timeout: float | None = None, steps: int = 1, tmpdir=None) -> Isolated:
    """``func()`` in a forked child process, under the interruption rule (the module docstring): code this
    process cannot stop at a step boundary -- another tool's engine in native code (libcosim, ecos, an
    FMU importer) -- runs there, so a signal never lands inside it, a crash in it costs only its answer,
    and a hang costs only its ``step_timeout``.

    * a stop signal (the flag, see :func:`.interrupt.stop_on_signals`): the child and every process it
      started (its process group) are killed at once; status 'interrupted';
    * ``step_timeout`` (s): the child is killed when its process tree has used no CPU for that long (an
      FMU that hangs blocked: asleep, waiting, deadlocked), and in any case after ``step_timeout *
      steps`` s (every one of its ``steps`` communication steps may take that long); status 'timeout';
    * ``tmpdir``: the child's ``$TMPDIR`` and ``tempfile`` folder (the caller removes it).

    ``func`` is not pickled (fork): a closure is fine; its value and exceptions are (else their text)."""
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_isolated_main, args=(child, func, os.getpid(), tmpdir), daemon=True)
    t0 = time.monotonic()
    with signals_blocked():
        proc.start()
    try:
        os.setpgid(proc.pid, proc.pid)    # also from here: killpg works from the first moment
    except OSError:
        pass
    child.close()
    cpu, progress = 0.0, t0
    try:
        while True:
            ready = wait([parent, proc.sentinel], timeout=_POLL)
            now = time.monotonic()
            if parent in ready:
                try:
                    kind, value = parent.recv()
                except (EOFError, OSError):
                    kind, value = None, None
                if kind is not None:
                    proc.join()
                    wall = time.monotonic() - t0
                    if kind == "ok":
                        return Isolated("ok", value=value, wall_s=wall)
                    return Isolated("error", error=value, wall_s=wall, note=f"{type(value).__name__}: {value}")
            if STOP.signal is not None:
                _kill_group(proc)
                return Isolated("interrupted", wall_s=now - t0, note=f"interrupted by {STOP.signal}")
            if parent in ready or (proc.sentinel in ready and not parent.poll()):
                proc.join()
                code = proc.exitcode
                how = f"signal {signal.Signals(-code).name}" if code is not None and code < 0 else f"status {code}"
                return Isolated("died", exitcode=code, wall_s=now - t0,
                                note=f"its process ended without an answer ({how}; a crash in native code?)")
            if step_timeout is not None:
                used = _cpu_seconds(proc.pid)
                if used is not None and used > cpu:
                    cpu, progress = used, now
                idle, total = now - progress, now - t0
                if idle > step_timeout or total > step_timeout * max(steps, 1):
                    _kill_group(proc)
                    why = (f"no progress (no CPU used) for {idle:.1f} s" if idle > step_timeout else
                           f"still running after {total:.1f} s = {max(steps, 1)} steps x the step timeout")
                    return Isolated("timeout", wall_s=total,
                                    note=f"{why}, more than the step timeout of {step_timeout:g} s (a hung FMU?); "
                                         "it was stopped")
    finally:
        parent.close()
        if proc.is_alive():               # an exception here (none expected): nothing may outlive us
            _kill_group(proc)


def ranges(indices) -> str:
    """[0, 1, 2, 5, 7, 8] -> '0-2, 5, 7-8' (how a command lists the runs not done)."""
    indices = sorted(indices)
    out, k = [], 0
    while k < len(indices):
        j = k
        while j + 1 < len(indices) and indices[j + 1] == indices[j] + 1:
            j += 1
        out.append(str(indices[k]) if j == k else f"{indices[k]}-{indices[j]}")
        k = j + 1
    return ", ".join(out)
