"""What the master does differently for FMI 2.0 and FMI 3.0 co-simulation FMUs.

The master is written against FMI 2.0 (fmpy's ``FMU2Slave``); an FMI 3.0 FMU (fmpy's ``FMU3Slave``)
differs in a few places only, all collected here so the FMI 2.0 path stays as it is:

* type names: FMI 3.0's Float64 / Int32 / Boolean / String are read as the FMI 2.0 names Real /
  Integer / Boolean / String (:func:`read_types_as_fmi2`), so plans, buffers and checks are shared and
  FMI 2.0 and FMI 3.0 FMUs connect to each other; other FMI 3.0 types (Float32, Int8 ... Binary,
  Clock) are not supported (a configuration error when used);
* function names (``fmi3GetFloat64`` for ``fmi2GetReal`` ...) and fmpy's method names;
* the raw calls of the step loop (:func:`raw_call`, :func:`raw_do_step`): get/set take the number of
  values as an extra argument, Booleans are one byte (``fmi3Boolean`` = C ``bool``; the master's buffers
  hold them as int32), doStep has four more (output) arguments -- not read: no early return is
  allowed at instantiation, and a ``terminateSimulation`` request is not acted on (an FMU that must
  stop returns an error or discard status, which the master does act on);
* instantiation (:func:`instantiate`): no callback struct, a log callback per instance; no
  setupExperiment -- the start and stop time go to ``fmi3EnterInitializationMode``
  (:func:`enter_initialization_mode`);
* the independent variable ``time`` is not an output and is never connected or recorded by default.
"""
from __future__ import annotations

import ctypes
import functools
from typing import Callable

from .fmi import FunctionTableOnce

__all__ = ["FMI3_TYPES", "fmi_version", "read_types_as_fmi2", "unsupported_types", "function_name", "method_name",
           "slave_class", "make_fmi3_logger", "instantiate", "enter_initialization_mode", "raw_call", "raw_do_step"]

FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}
_FMI3_NAMES = {v: k for k, v in FMI3_TYPES.items()}
_LABELS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")


def fmi_version(md) -> int:
    """2 or 3: the major FMI version of a model description (fmpy's)."""
    return 3 if str(md.fmiVersion).startswith("3") else 2


def read_types_as_fmi2(md) -> list[str]:
    """Rename the FMI 3.0 types of ``md``'s variables to their FMI 2.0 names, in place (``md`` is the
    master's own parse); return the names of variables of other, unsupported FMI 3.0 types."""
    unsupported = []
    for v in md.modelVariables:
        if v.type in FMI3_TYPES:
            v.type = FMI3_TYPES[v.type]
        elif v.causality != "independent":
            unsupported.append(f"{v.name} ({v.type})")
    return unsupported


def unsupported_types(system, interfaces) -> list[str]:
    """A problem for every connected or set variable whose type the master does not handle (an FMI 3.0
    type other than Float64, Int32, Boolean, String); ``interfaces``: {component: {name: variable}}."""
    used = [conn.start for conn in system.connections] + [conn.end for conn in system.connections]
    used += [(c.name, p) for c in system.components for p in c.parameters]
    problems = []
    for a, b in dict.fromkeys(used):
        v = interfaces.get(a, {}).get(b)
        if v is not None and v.type not in _FMI3_NAMES:
            problems.append(f"{a}.{b}: FMI type {v.type} is not supported (Float64/Real, Int32/Integer, "
                            "Boolean, String)")
    return problems


def function_name(fmi: int, action: str, typ: str) -> str:
    """``fmi2GetReal`` / ``fmi3GetFloat64`` ... for ``action`` 'Get' or 'Set' and an FMI 2.0 type name."""
    return f"fmi2{action}{typ}" if fmi == 2 else f"fmi3{action}{_FMI3_NAMES[typ]}"


def method_name(fmi: int, action: str, typ: str) -> str:
    """fmpy's wrapper method: ``getReal`` / ``getFloat64`` ..."""
    return action.lower() + (typ if fmi == 2 else _FMI3_NAMES[typ])


@functools.lru_cache(maxsize=None)
def slave_class():
    """fmpy's ``FMU3Slave`` with its table of FMI functions derived once per process (as the FMI 2.0
    class of the master, :class:`.fmi.FunctionTableOnce`), and the bound functions of a library kept
    loaded taken as they are."""
    from fmpy.fmi3 import FMU3Slave

    class FMU3SlaveFast(FunctionTableOnce, FMU3Slave):   # fmpy takes the "fmi3" prefix for a name not FMU1/FMU2
        pass

    return FMU3SlaveFast


def make_fmi3_logger(log: list, name: str, run_log: list):
    """The fmi3 log callback of one instance: every message into ``log`` and ``run_log`` (FMI 3.0 passes
    no instance name: the callback is per instance)."""
    from fmpy.fmi3 import fmi3LogMessageCallback

    def logger(env, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        lab = _LABELS[status] if 0 <= status < len(_LABELS) else str(status)
        line = f"[{lab}] {text}"
        log.append(line)
        run_log.append((name, line))

    return fmi3LogMessageCallback(logger)


def instantiate(slave, callback, logging_on: bool) -> None:
    """fmi3InstantiateCoSimulation through fmpy, with the instance's log callback."""
    slave.instantiate(visible=False, loggingOn=bool(logging_on), logMessage=callback)


def enter_initialization_mode(slave, start_time: float, stop_time: float | None) -> None:
    slave.enterInitializationMode(tolerance=None, startTime=start_time, stopTime=stop_time)


def raw_call(fmi: int, action: str, typ: str, fn, n: int) -> Callable:
    """The raw get/set function ``fn`` as the step loop calls it: ``f(component, vrs, n, ptr) -> status``
    with ``ptr`` a ctypes array of double (Real) or int (Integer, Boolean). FMI 2.0: ``fn`` itself."""
    if fmi == 2:
        return fn
    if typ != "Boolean":
        def call(comp, vrs, nv, ptr, _fn=fn):
            return _fn(comp, vrs, nv, ptr, nv)
        return call
    tmp = (ctypes.c_bool * n)()      # fmi3Boolean is one byte; the loop's buffers hold int32
    if action == "Get":
        def get_bool(comp, vrs, nv, ptr, _fn=fn, _tmp=tmp):
            status = _fn(comp, vrs, nv, _tmp, nv)
            ptr[:] = _tmp[:]
            return status
        return get_bool

    def set_bool(comp, vrs, nv, ptr, _fn=fn, _tmp=tmp):
        _tmp[:] = [bool(x) for x in ptr]
        return _fn(comp, vrs, nv, _tmp, nv)
    return set_bool


def raw_do_step(fmi: int, fn) -> Callable:
    """The raw doStep as the loop calls it: ``f(component, t, h, no_set_state_prior) -> status``."""
    if fmi == 2:
        return fn
    event, terminate, early, last = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()
    refs = (ctypes.byref(event), ctypes.byref(terminate), ctypes.byref(early), ctypes.byref(last))

    def do_step(comp, t, h, flag, _fn=fn, _e=refs[0], _s=refs[1], _r=refs[2], _l=refs[3]):
        return _fn(comp, t, h, flag, _e, _s, _r, _l)
    return do_step
