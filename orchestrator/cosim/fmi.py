"""Calling FMUs through fmpy: the loaded instance, the fmpy slave class (the one way it is wrapped),
status checking with the FMU's log lines, and the logger callbacks."""
from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass, field
from typing import Callable

from fmpy.fmi1 import FMICallException, calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

from .errors import FMUCallError, SimulationError
from .system import Component


@dataclass
class Instance:
    component: Component
    md: object
    unzip_dir: str
    variables: dict
    slave: object = None
    callbacks: object = None
    log: list = field(default_factory=list)
    instantiated: bool = False
    failed: bool = False
    fatal: bool = False
    fmi: int = 2                 # major FMI version (standards.fmi_version)


@functools.lru_cache(maxsize=None)
def slave_class():
    """fmpy's ``FMU2Slave`` with its table of FMI functions derived once per process.

    fmpy derives the ctypes signature of every fmi2 function from its Python wrappers with
    ``inspect.signature`` at every load (~2 ms per instance, 40 % of loading five FMUs). The derived
    (argnames, argtypes, restype) are the same for every library; this subclass computes them with
    fmpy's own code the first time and only binds them to the library afterwards."""
    class FMU2SlaveFast(FMU2Slave):   # the name must start with "FMU2": fmpy picks the prefix by it
        _table = None                 # ((name, argnames, argtypes, restype), ...)

        def _loadFunctions(self):
            cls = type(self)
            if cls._table is None:
                super()._loadFunctions()
                cls._table = tuple((name, f.argnames, f.argtypes, f.restype) for name, f in self._functions.items())
                return
            for name, argnames, argtypes, restype in cls._table:
                c_fun = getattr(self.dll, name)
                c_fun.argnames, c_fun.argtypes, c_fun.restype = argnames, argtypes, restype
                self._functions[name] = c_fun

    return FMU2SlaveFast


def wrap_functions(slave, wrap: Callable[[str, object], object]) -> None:
    """Replace every entry of ``slave``'s table of FMI functions by ``wrap(name, function)``.

    Every FMI call goes through that table -- fmpy's own methods and the step loop's raw calls alike --
    so a wrapper sees them all; the class itself is never patched. Used by the watchdog (to report the
    call under way) through ``CoSimulation(..., on_slave=...)``."""
    table = slave._functions
    for name, fn in list(table.items()):
        wrapped = wrap(name, fn)
        for attr in ("restype", "argtypes", "argnames"):   # fmpy reads the ctypes signature off the entry
            if not hasattr(wrapped, attr) and hasattr(fn, attr):
                setattr(wrapped, attr, getattr(fn, attr))
        table[name] = wrapped


class Caller:
    """Wraps FMI calls: converts status exceptions into FMUCallError with the FMU's log lines
    (its own, plus whatever any instance logged during the failing call)."""

    def __init__(self, inst: Instance, run_log: list):
        self.inst = inst
        self.run_log = run_log

    def _lines(self, start: int) -> list:
        during = [f"({name}) {line}" if name != self.inst.component.name else line
                  for name, line in self.run_log[start:]]
        own = [line for line in self.inst.log if line not in during]
        return own[-10:] + during

    def __call__(self, function: str, t: float, fn, *args):
        start = len(self.run_log)
        try:
            return fn(*args)
        except FMICallException as exc:
            self.inst.failed = exc.status >= 3
            self.inst.fatal = exc.status >= 4
            raise FMUCallError(self.inst.component.name, function, exc.status, t, self._lines(start)) from None
        except SimulationError:
            raise
        except Exception as exc:  # ctypes errors, fmpy exceptions
            self.inst.failed = True
            raise FMUCallError(self.inst.component.name, function, 3, t, self._lines(start),
                               detail=f"{type(exc).__name__}: {exc}") from None


def make_callbacks(inst: Instance, router: dict):
    """fmi2 callbacks whose logger files each message under the instance name the FMU passes.

    pythonfmu 0.7.0 keeps one logger for all instances that share its wrapper library (the last one
    instantiated), so messages are routed by the ``instanceName`` argument, not by the callback
    struct they arrived through. ``router`` maps instance name -> log list; every line also goes to
    ``router['*']`` (the run's log in arrival order)."""
    labels = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")

    def logger(env, instance_name, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        name = instance_name.decode("utf-8", "replace") if instance_name else inst.component.name
        lab = labels[status] if 0 <= status < len(labels) else str(status)
        line = f"[{lab}] {text}"
        router.get(name, inst.log).append(line)
        router["*"].append((name, line))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(cb))
    return cb
