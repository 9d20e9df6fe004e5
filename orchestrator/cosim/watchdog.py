"""Run a co-simulation in a child process that is killed when one FMI call takes too long.

The in-process master (:mod:`.master`) cannot interrupt an FMU that hangs inside ``fmi2DoStep``: the
call is native code holding the thread. :func:`run_watched` therefore runs the whole co-simulation
(``CoSimulation(system).run(experiment)``, unchanged) in a child process started with ``spawn`` and
watches it from the parent:

* before every FMI call the child writes into a small shared array which instance it calls, which
  function, the simulation time and the wall-clock start of the call (``time.monotonic``, one clock
  for all processes on Linux); after the call it clears the start;
* every recorded row is streamed back over a pipe as soon as the step is complete;
* the parent polls: when a call of the stepping phase has been running for more than
  ``step_timeout`` seconds (or loading and initialisation take more than ``start_timeout``), the child
  is killed (SIGKILL), reaped, its extraction folder removed, and the result holds the rows streamed
  so far with ``status = 'timeout'`` and a :class:`StepTimeoutError` naming the FMU instance, the FMI
  function and the time.

When the child finishes (normally or with discard/error/fatal/divergence) its own
:class:`CosimResult` is returned: bit-identical to an in-process run. A configuration error raised in
the child is raised again in the parent; a child that dies (a crash in native code) gives
``status = 'error'`` with the partial rows. Nothing is left running in any case.

How the child observes the calls: every fmpy ``FMU2Slave`` created in the child gets the entries of its
FMI function table (``_functions``, through which fmpy's methods and a master calling the raw
functions alike make every call) wrapped so that each call is reported. This is done only in the child, which exists for
this one run. Cost: two shared-memory writes per FMI call and one pipe
message per step, plus reading the recorded variables once more per step (the rows are read through
the same FMI getters the master uses, between steps, so the values are the master's).
"""
from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import os
import shutil
import signal
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Callable

import numpy as np
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from . import errors as _errors
from . import standards
from .errors import ConfigurationError, CosimError, Interrupted, SimulationError, StepTimeoutError
from .fmi import wrap_functions
from .fmu_paths import safe_temp_root
from .hygiene import fmu_paths_last
from .interface import check_system, read_interface
from .interrupt import STOP, STOP_SIGNALS, install_stop_handlers, stop_on_signals
from .master import CoSimulation
from .pool import die_with_parent
from .system import CosimResult, Experiment, RunStatus, System, recorded_variables

# layout of the shared array written by the child
_START, _INSTANCE, _FUNCTION, _TIME, _PHASE = range(5)
_PHASE_LOADING, _PHASE_STEPPING = 0.0, 1.0


def _fmi_names() -> tuple:
    """The fmi2/fmi3 functions of fmpy's FMU2Slave/FMU3Slave, in a fixed order (the code written to the
    shared array)."""
    return tuple(sorted({n for cls, prefix in ((FMU2Slave, "fmi2"), (FMU3Slave, "fmi3"))
                         for n in dir(cls) if n.startswith(prefix)}))


_FMI_NAMES = _fmi_names()
_DO_STEPS = ("fmi2DoStep", "fmi3DoStep")


@dataclass(frozen=True)
class WatchdogConfig:
    """Limits of a watched run.

    step_timeout  : s wall -- longest one FMI call may take once stepping has started
    start_timeout : s wall -- longest the child may take to start, load and initialise all FMUs
                    (the first instantiation of a pythonfmu FMU imports numpy/scipy: allow seconds)
    exit_timeout  : s wall -- how long a finished child may take to exit before it is killed
    poll_interval : s wall -- how often the parent checks the child
    """

    step_timeout: float
    start_timeout: float = 120.0
    exit_timeout: float = 10.0
    poll_interval: float = 0.02

    def __post_init__(self):
        problems = [f"{name} = {getattr(self, name)!r} s must be a finite number > 0"
                    for name in ("step_timeout", "start_timeout", "exit_timeout", "poll_interval")
                    if not isinstance(getattr(self, name), (int, float)) or not math.isfinite(getattr(self, name))
                    or getattr(self, name) <= 0]
        if problems:
            raise ConfigurationError(problems, "watchdog")


# --------------------------------------------------------------------------------------------
# errors across the process boundary (the structured errors have keyword-only constructors, which
# pickle cannot rebuild)
# --------------------------------------------------------------------------------------------

_ERROR_ATTRS = ("instance", "time", "log", "function", "status", "variable", "value", "bound", "problems", "what",
                "timeout", "signal", "steps")


def _pack_error(exc: BaseException | None):
    if exc is None:
        return None
    attrs = {a: getattr(exc, a) for a in _ERROR_ATTRS if hasattr(exc, a)}
    return {"type": type(exc).__name__, "module": type(exc).__module__, "message": str(exc), "attrs": attrs,
            "traceback": "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))}


def _unpack_error(packed) -> BaseException | None:
    if packed is None:
        return None
    cls = getattr(_errors, packed["type"], None)
    if not (isinstance(cls, type) and issubclass(cls, CosimError) and packed["module"] == _errors.__name__):
        return SimulationError(f"the co-simulation process raised {packed['type']}: {packed['message']}\n"
                               f"{packed['traceback']}")
    exc = cls.__new__(cls)
    Exception.__init__(exc, packed["message"])
    exc.__dict__.update(packed["attrs"])
    return exc


# --------------------------------------------------------------------------------------------
# the child
# --------------------------------------------------------------------------------------------

def _record_plan(system: System, exp: Experiment):
    """The master's recorded columns: (names, [(instance, type, [vr], [col])])."""
    variables = {c.name: read_interface(c.fmu) for c in system.components}
    record = recorded_variables({name: md.modelVariables for name, (md, _) in variables.items()}, exp)
    plan: dict = {}
    for col, (a, b) in enumerate(record):
        v = variables[a][1].get(b)
        if v is None:
            return [f"{a}.{b}" for a, b in record], None   # the master reports it
        vrs, cols = plan.setdefault((a, v.type), ([], []))
        vrs.append(v.valueReference)
        cols.append(col)
    return [f"{a}.{b}" for a, b in record], [(a, t, vrs, cols) for (a, t), (vrs, cols) in plan.items()]


def _child_main(conn, shared, system: System, exp: Experiment, workdir: str) -> None:
    """Entry point of the child process (module level: ``spawn`` imports it)."""
    install_stop_handlers(force=True)   # started with SIGINT/SIGTERM ignored: from here they stop the run
    die_with_parent()                   # the kernel kills it if the watching process dies
    fmu_paths_last()
    index = {c.name: float(i) for i, c in enumerate(system.components)}
    slaves: dict = {}
    first_step = [True]
    codes = {name: float(i) for i, name in enumerate(_FMI_NAMES)}

    class Reported:
        """Stands in for one ctypes function of one instance: reports the call, then makes it."""

        def __init__(self, fn, name: str, instance: float):
            self.fn, self.name, self.code, self.instance = fn, name, codes.get(name, -1.0), instance
            self.restype, self.argtypes = fn.restype, fn.argtypes
            self.argnames = getattr(fn, "argnames", None)

        def __call__(self, *args):
            if self.name in _DO_STEPS:
                shared[_TIME] = float(args[1])       # (component, currentCommunicationPoint, h, ...)
                if first_step[0]:
                    first_step[0] = False
                    send_row(0)                      # the master recorded row 0 just before the first doStep
                    shared[_PHASE] = _PHASE_STEPPING
            shared[_INSTANCE] = self.instance
            shared[_FUNCTION] = self.code
            shared[_START] = time.monotonic()
            try:
                return self.fn(*args)
            finally:
                shared[_START] = 0.0

    def on_slave(slave) -> None:
        # every FMI call of the instance goes through its function table: wrapping the entries sees them all
        slaves[slave.instanceName] = slave
        inst = index.get(slave.instanceName, -1.0)
        wrap_functions(slave, lambda name, fn: Reported(fn, name, inst))

    try:
        names, plan = _record_plan(system, exp)
        conn.send(("names", names))
        getters = ("Real", "Integer", "Boolean")

        def send_row(k: int) -> None:
            if plan is None:
                return
            row = [math.nan] * len(names)
            for inst, typ, vrs, cols in plan:
                if typ in getters:
                    slave = slaves[inst]
                    getter = standards.method_name(3 if isinstance(slave, FMU3Slave) else 2, "Get", typ)
                    for col, val in zip(cols, getattr(slave, getter)(vrs)):
                        row[col] = float(val)
            conn.send(("row", k, row))

        def progress(k, n):
            send_row(k)

        res = CoSimulation(system, workdir=workdir, on_slave=on_slave).run(exp, progress=progress)
        error, res.error = res.error, None
        conn.send(("done", res, _pack_error(error)))
    except BaseException as exc:  # noqa: BLE001 -- reported to the parent, which raises it
        conn.send(("raise", _pack_error(exc)))
    finally:
        conn.close()


# --------------------------------------------------------------------------------------------
# the parent
# --------------------------------------------------------------------------------------------

def run_watched(system: System, exp: Experiment, config: WatchdogConfig | float,
                progress: Callable[[int, int], None] | None = None) -> CosimResult:
    """Run ``exp`` on ``system`` in a child process under a watchdog; see the module docstring.

    ``config`` is a :class:`WatchdogConfig` or just the step timeout in seconds. ``progress(k, n)``
    is called in the parent as rows arrive. The returned result carries ``child_pid`` and
    ``child_exitcode`` (negative: killed by that signal).
    """
    cfg = config if isinstance(config, WatchdogConfig) else WatchdogConfig(step_timeout=float(config))
    problems = check_system(system)
    if problems:          # fail fast, without starting a process
        raise ConfigurationError(problems, "system")
    ctx = mp.get_context("spawn")
    shared = ctx.Array("d", 5, lock=False)
    recv_conn, send_conn = ctx.Pipe(duplex=False)
    workdir = tempfile.mkdtemp(prefix="auvcosim-watch-", dir=safe_temp_root())
    proc = ctx.Process(target=_child_main, args=(send_conn, shared, system, exp, workdir),
                       name="auv-cosim watched run", daemon=True)
    names: list = []
    rows: dict = {}
    final = None
    timeout_error = None
    t_start = time.monotonic()
    forwarded = [0.0, None]       # when the stop request was last passed to the child, and since when
    with stop_on_signals():     # a signal now asks the child to stop; this process then cleans up
        try:
            fmu_paths_last()          # the child starts with this process's sys.path: FMU folders last
            with _signals_ignored():  # ... and with SIGINT/SIGTERM ignored until its own handlers are in place
                proc.start()
            send_conn.close()

            def handle(msg) -> None:
                nonlocal names, final
                if msg[0] == "names":
                    names = msg[1]
                elif msg[0] == "row":
                    rows[msg[1]] = msg[2]
                    if progress is not None and msg[1] > 0:
                        progress(msg[1], exp.n_steps)
                else:
                    final = msg

            while final is None:
                try:
                    while final is None and recv_conn.poll(cfg.poll_interval):
                        handle(recv_conn.recv())
                        if STOP.signal is not None and time.monotonic() - forwarded[0] > 0.2:
                            break                            # pass the stop request on (below)
                except EOFError:
                    break                                    # the child closed the pipe (died or finished)
                if final is not None or not proc.is_alive():
                    break
                now = time.monotonic()
                if STOP.signal is not None:
                    if forwarded[1] is None:
                        forwarded[1] = now
                    if now - forwarded[0] > 0.2:      # again until it answers: it may not be listening yet
                        forwarded[0] = now
                        _send(proc, STOP.signal)
                    if now - forwarded[1] > cfg.exit_timeout:
                        proc.kill()               # it did not stop within the grace time: its rows so far
                        break
                started = shared[_START]
                if shared[_PHASE] == _PHASE_STEPPING:
                    stuck, limit, what = (started > 0 and now - started > cfg.step_timeout), cfg.step_timeout, "step"
                else:
                    stuck, limit, what = now - t_start > cfg.start_timeout, cfg.start_timeout, "start"
                if stuck:
                    proc.kill()
                    timeout_error = _timeout_error(system, shared, limit, what, started > 0)
                    break
            while final is None:                              # drain what the child sent before it ended
                try:
                    if not recv_conn.poll(0.0 if not proc.is_alive() else cfg.poll_interval):
                        if not proc.is_alive():
                            break
                        continue
                    handle(recv_conn.recv())
                except (EOFError, OSError):
                    break
        finally:
            proc.join(cfg.exit_timeout)
            if proc.is_alive():
                proc.kill()
                proc.join()
            recv_conn.close()
            shutil.rmtree(workdir, ignore_errors=True)
            stopped_by = STOP.signal

    if final is not None and final[0] == "raise":
        raise _unpack_error(final[1])
    if final is not None:
        res = final[1]
        res.error = _unpack_error(final[2])
    else:
        res = _partial(names, rows, exp)
        if stopped_by is not None:
            res.status, res.stopped_by = RunStatus.INTERRUPTED, stopped_by
            res.error = Interrupted(stopped_by, exp.start_time + exp.step_size * max(len(res.time) - 1, 0),
                                    max(len(res.time) - 1, 0))
        elif timeout_error is not None:
            res.status, res.error = RunStatus.TIMEOUT, timeout_error
        else:
            res.status = RunStatus.ERROR
            res.error = SimulationError(f"the co-simulation process died (exit code {proc.exitcode}) at "
                                        f"t = {shared[_TIME]:g} s", instance=_instance_name(system, shared),
                                        time=shared[_TIME])
    if final is None:      # rows streamed before a kill, a timeout or a stop: the wall time until then
        res.wall_time = time.monotonic() - t_start
    res.child_pid = proc.pid
    res.child_exitcode = proc.exitcode
    return res


def _send(proc, name: str) -> None:
    try:
        os.kill(proc.pid, getattr(signal, name))
    except (OSError, AttributeError, TypeError):
        pass


@contextlib.contextmanager
def _signals_ignored():
    """SIGINT and SIGTERM ignored in this block (main thread only): a child started here inherits that,
    so a Ctrl-C cannot kill it while it imports, before it installs its own handlers."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _instance_name(system: System, shared) -> str | None:
    i = int(shared[_INSTANCE])
    return system.components[i].name if 0 <= i < len(system.components) else None


def _timeout_error(system: System, shared, limit: float, what: str, in_call: bool) -> StepTimeoutError:
    name = _instance_name(system, shared)
    t = float(shared[_TIME])
    code = int(shared[_FUNCTION])
    function = _FMI_NAMES[code] if in_call and 0 <= code < len(_FMI_NAMES) else None
    if what == "step":
        msg = (f"FMU {name!r}: {function} at t = {t:g} s did not return within the step timeout of "
               f"{limit:g} s; the co-simulation process was killed")
    else:
        where = f" (in {function} of FMU {name!r})" if in_call and name else ""
        msg = (f"loading and initialisation did not finish within {limit:g} s{where}; "
               "the co-simulation process was killed")
    err = StepTimeoutError(msg, instance=name, time=t)
    err.function, err.timeout = function, limit
    return err


def _partial(names: list, rows: dict, exp: Experiment) -> CosimResult:
    """The rows 0..k streamed without a gap, as a CosimResult."""
    n = 0
    while n in rows:
        n += 1
    values = np.array([rows[k] for k in range(n)], dtype=float).reshape(n, len(names))
    times = exp.start_time + exp.step_size * np.arange(n)
    return CosimResult(list(names), times, values)


def run_maybe_watched(system: System, exp: Experiment, step_timeout: float | None = None) -> CosimResult:
    """One co-simulation: in this process, or under the watchdog when ``step_timeout`` (s) is given (a
    hung FMU then costs only this run, ``status = 'timeout'``, named). What every command that runs
    many co-simulations calls for each of them (``--step-timeout``)."""
    if step_timeout is None:
        return CoSimulation(system).run(exp)
    return run_watched(system, exp, step_timeout)
