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
    defaultCallbacks,
    fmi2CoSimulation,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

from .errors import FMUCallError, SimulationError
from .fmu_paths import resource_uri
from .system import Component


@dataclass
class Instance:
    component: Component
    md: object
    unzip_dir: str
    variables: dict
    kept: bool = False          # from the shared extraction cache: its library stays loaded (keep_loaded)
    slave: object = None
    callbacks: object = None
    log: list = field(default_factory=list)
    instantiated: bool = False
    failed: bool = False
    fatal: bool = False
    fmi: int = 2                 # major FMI version (standards.fmi_version)


class FunctionTableOnce:
    """Mixin before fmpy's ``FMU2Slave`` / ``FMU3Slave``: the table of FMI functions derived once per class.

    fmpy derives the ctypes signature of every FMI function from its Python wrappers with
    ``inspect.signature`` at every load. The derived (argnames, argtypes, restype) are the same for every
    library: the first load computes them with fmpy's own code and keeps them on the concrete class
    (``_table``); later loads only bind them to the library, or take a kept library's bound functions as
    they are (:func:`kept_functions`)."""

    _table = None                 # ((name, argnames, argtypes, restype), ...), set on the concrete class

    def _loadFunctions(self):
        cls = type(self)
        if cls._table is None:
            super()._loadFunctions()
            cls._table = tuple((name, f.argnames, f.argtypes, f.restype) for name, f in self._functions.items())
            return
        kept = kept_functions(self.dll._name)
        if kept is not None:         # a library kept loaded: its bound functions stay valid
            self._functions.update(kept)
            return
        for name, argnames, argtypes, restype in cls._table:
            c_fun = getattr(self.dll, name)
            c_fun.argnames, c_fun.argtypes, c_fun.restype = argnames, argtypes, restype
            self._functions[name] = c_fun


@functools.lru_cache(maxsize=None)
def slave_class():
    """fmpy's ``FMU2Slave`` with its table of FMI functions derived once per process
    (:class:`FunctionTableOnce`: fmpy's derivation cost ~2 ms per instance, 40 % of loading five FMUs)
    and the resource URI of :func:`.fmu_paths.resource_uri`."""
    class FMU2SlaveFast(FunctionTableOnce, FMU2Slave):   # the name must start with "FMU2": fmpy picks the prefix by it
        def instantiate(self, visible=False, callbacks=None, loggingOn=False):
            """fmpy's ``instantiate`` with the resource URI of :func:`.fmu_paths.resource_uri`: the
            standard one, except for a pythonfmu FMU in a folder whose escaped URI pythonfmu 0.7.0
            cannot decode (it would crash the host)."""
            self.callbacks = defaultCallbacks if callbacks is None else callbacks
            self.component = self.fmi2Instantiate(self.instanceName.encode("utf-8"), fmi2CoSimulation,
                                                  self.guid.encode("utf-8"),
                                                  resource_uri(self.unzipDirectory).encode("utf-8"),
                                                  ctypes.byref(self.callbacks), visible, loggingOn)
            if not self.component:
                raise RuntimeError("fmi2Instantiate returned no instance (the FMU could not be instantiated; "
                                   "its log lines follow)")

    return FMU2SlaveFast


_KEPT: dict = {}   # library path -> (ctypes.CDLL, its bound FMI functions): the libraries kept loaded


def kept_functions(path: str) -> dict | None:
    """The bound FMI functions of the library ``path`` if it is kept loaded (:func:`keep_loaded`), else None.
    A slave class's ``_loadFunctions`` takes them instead of binding every function again (FMI 3.0:
    ~0.9 ms per instance for its ~90 functions)."""
    kept = _KEPT.get(path)
    return None if kept is None else kept[1]


def keep_loaded(slave) -> None:
    """Keep the library of ``slave`` loaded for the rest of the process (one more dlopen of the same file).

    fmpy unloads an FMU's library when its instance is freed, so every run loaded the five libraries
    again: mapping, relocation and the lazy binding of every symbol on first call, looked up through all
    the libraries the process has loaded (numpy, scipy, ...) -- most of the ~3-4 ms per FMU that
    instantiating took in a run against ~1 ms for a library still loaded. For FMUs of the shared
    extraction cache only (a folder that lives on), not for per-run temporary extractions. The bound
    function table is kept with it (later instances of that library skip binding it again); call this
    before anything wraps the slave's functions."""
    path = slave.dll._name
    if path not in _KEPT:
        lib = ctypes.CDLL(path)
        _finalize_before_exit(lib)
        _KEPT[path] = (lib, dict(slave._functions))


def _finalize_before_exit(lib) -> None:
    """For a pythonfmu 0.7.0 library kept loaded until the process exits: register its own exported
    ``finalizePythonInterpreter`` to run at exit before the library's static destructors.

    0.7.0 keeps its interpreter guard in a static ``std::shared_ptr`` and resets it again from a
    destructor hook; at exit the second release corrupts the heap ("corrupted double-linked list",
    the process aborts). Registered now, after the library's statics, the function runs first and
    leaves both later releases an empty pointer (the FMU-side copy of this fix, in the FMUs' embedded
    interface module, covers the first such library only). Nothing happens for other libraries."""
    try:
        finalize = ctypes.cast(lib.finalizePythonInterpreter, ctypes.c_void_p)
        cxa_atexit = ctypes.CDLL(None).__cxa_atexit
    except (AttributeError, OSError):
        return
    cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    cxa_atexit.restype = ctypes.c_int
    cxa_atexit(finalize, None, None)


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


_FMPY_PRINT_LOGGER = []   # fmpy's printing logger as a C callback, kept alive for the process


def restore_fmpy_logger() -> None:
    """Point fmpy's native logger proxy back at a logger that lives as long as the process.

    fmpy's proxy (``fmpy.logging.addLoggerProxy``, which formats the variadic arguments) forwards
    every message to ONE global Python callback: the one registered last -- here a run's own
    (:func:`make_callbacks`), garbage after the run. An FMU that logs through fmpy's default
    callbacks later in the process (``fmpy.simulate_fmu`` of an FMU Container logs at
    fmi2Instantiate) then called freed memory and crashed the process (measured). Called after
    every run."""
    from fmpy.fmi2 import printLogMessage

    if not _FMPY_PRINT_LOGGER:
        _FMPY_PRINT_LOGGER.append(fmi2CallbackLoggerTYPE(printLogMessage))
    cb = fmi2CallbackFunctions()
    cb.logger = _FMPY_PRINT_LOGGER[0]
    addLoggerProxy(ctypes.byref(cb))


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
