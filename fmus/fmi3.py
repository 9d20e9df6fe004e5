"""FMI 3.0 adapter: the project's FMU interface (core.py) on pythonfmu3's ``Fmi3Slave``.

An FMI 3.0 build stages this module as the FMU's private ``interface`` module, so the same ``slave.py``
that builds the FMI 2.0 FMU builds the FMI 3.0 one. Everything version-neutral is in :mod:`core`; here:

* the layout (:func:`fmi3_layout`): value reference 0 is the independent variable ``time`` (FMI 3.0
  requires exactly one); then every declared variable in declaration order, except that the elements
  ``a[1]..a[n]`` of a *local* Real vector whose elements share unit, range, variability and ``initial``
  are published as one FMI 3 array variable ``a`` (``<Dimension start="n"/>``). A vector whose elements
  carry different units (the plant's state [m, m, rad, m/s, m/s, rad/s]) stays n scalars ``a[i]``: an
  FMI 3 array has one unit. Parameters, inputs and outputs always stay scalars, so every tool
  (scenarios, SSP connections, parameter sets) addresses them by the same names under both standards;
* registration on pythonfmu3 (Float64 / Int32 / Boolean / String), the FMI 3 callbacks bound to the
  core (``get_float64``, ``set_float64``, ``get_int32`` ... ``do_step``), and the Int64/UInt64 callbacks
  pythonfmu3 also routes to Python answered with an error instead of an exception;
* statuses: pythonfmu3 lets ``do_step`` return a status, so a refused or failed step (a rejected host
  value, an exception in the model, a non-finite output) returns **fmi3Error**; a step the slave
  rejects itself (``step`` returns False) fmi3Discard. Setters cannot return a status in pythonfmu3
  (an exception would become fmi3Fatal and free the Python instance): a bad value is logged with
  fmi3Error and the next doStep returns fmi3Error. pythonfmu3 logs every message whatever ``loggingOn``
  says and does not treat it as a printf format;
* the start time: pythonfmu3 0.3.4 drops the arguments of ``fmi3EnterInitializationMode`` (no
  ``setup_experiment`` call), so the FMU cannot know the start time. It assumes 0.0 (``time`` starts
  there, ``setup_experiment(0.0)`` is called on entering initialisation), and a first doStep from any
  other time returns fmi3Error naming the problem instead of silently computing with the wrong start;
* the FMU state carries ``time`` besides every declared variable (and the pending problems);
* the exit-time fix of the wrapper library (same defect as pythonfmu 0.7.0's), per library file.

This module is EMBEDDED into every FMI 3.0 FMU, so it depends only on the standard library, numpy,
pythonfmu3 and core.py.
"""
from __future__ import annotations

import functools
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

from pythonfmu3 import Boolean, Dimension, Float64, Int32, String
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Variability
from pythonfmu3.enums import Fmi3Status as Status
from pythonfmu3.fmi3slave import Fmi3Slave, Fmi3StepResult

from auvcosim.fmus.core import (ADAPTER_EXPORTS, with_typed_callbacks, Binding, Causality, DeferredRegistry, FmiVariable, Initial, InterfaceError,
                                LazyArray, SlaveCore, Var, Variability, VarType, array_vars, attrsetter, binding,
                                check_interface, check_value, default_initial, has_start, interface_table,
                                output_dependencies, real_params)

__all__ = ["STANDARD", "TIME", "TIME_VR", "TYPE_NAMES", "Status", "InterfaceSlave", "fmi3_layout", "fix_exit_of",
           *ADAPTER_EXPORTS]

STANDARD = 3
TIME = "time"          # the independent variable
TIME_VR = 0
TYPE_NAMES = {VarType.Real: "Float64", VarType.Integer: "Int32", VarType.Boolean: "Boolean",
              VarType.String: "String"}
_ASSUMED_START = 0.0


def _array_key(v: Var) -> tuple:
    return (v.causality, v.variability, v.type, v.unit, v.min, v.max, v.initial)


def _array_description(members: Sequence[Var]) -> str:
    """``"<shared description> [label 1, label 2, ...]"`` from array_vars' ``"<description>: <label>"``."""
    heads = {m.description.rsplit(": ", 1)[0] for m in members}
    labels = [m.description.rsplit(": ", 1)[1] if ": " in m.description else "" for m in members]
    if len(heads) == 1 and all(labels):
        return f"{heads.pop()} [{', '.join(labels)}]"
    return members[0].description


def fmi3_layout(variables: Sequence[Var]) -> tuple[FmiVariable, ...]:
    """The FMI 3 variables of a declaration (``time`` excluded; it is value reference :data:`TIME_VR`).

    Value references count from 1 in declaration order. A run ``a[1]..a[n]`` of local Real elements
    (all of the vector ``a``, consecutive) with one unit, range, variability and initial becomes one
    array variable ``a``; everything else one scalar each (see the module docstring for why).
    """
    check_interface(tuple(variables))
    counts: dict[str, int] = {}
    for v in variables:
        b = binding(v.name)
        if b.index is not None:
            counts[b.attr] = counts.get(b.attr, 0) + 1
    out: list[FmiVariable] = []
    i, vr = 0, TIME_VR + 1
    while i < len(variables):
        v = variables[i]
        b = binding(v.name)
        if b.index == 0 and v.causality == Causality.local and v.type == VarType.Real:
            n = counts[b.attr]
            run = tuple(variables[i:i + n])
            if (len(run) == n and all(binding(m.name) == Binding(b.attr, k) for k, m in enumerate(run))
                    and len({_array_key(m) for m in run}) == 1):
                out.append(FmiVariable(vr, v.name[:v.name.rindex("[")], VarType.Real, run, is_array=True))
                i, vr = i + n, vr + 1
                continue
        out.append(FmiVariable(vr, v.name, v.type, (v,)))
        i, vr = i + 1, vr + 1
    names = [fv.name for fv in out]
    if TIME in names or len(set(names)) != len(names):
        raise InterfaceError(f"FMI 3 names must be unique and not {TIME!r} (the independent variable): {names}")
    return tuple(out)


_FIXED_LIBRARIES: set = set()   # wrapper libraries whose exit fix is registered (a cache, no result state)
_FIXED_RESOURCES: set = set()   # resources folders whose library is among them (no search at every instantiation)


def fix_exit_of(resources: str | None) -> bool:
    """Register the exit fix for the wrapper library of the FMU whose resources folder is ``resources``.

    pythonfmu3 0.3.4's wrapper has pythonfmu 0.7.0's defect (fmi2.py, ``_reset_pythonfmu_guard_at_exit``):
    a static ``std::shared_ptr`` to its interpreter guard is released by its destructor at exit and
    again by the library's ``__attribute__((destructor))`` hook. Here the library is found by its path
    (every FMU's copy has the same soname ``libpythonfmu-export.so`` -- as pythonfmu 0.7.0's does, so
    looking it up by soname could find the other package's library in a mixed process) and its own
    ``finalizePythonInterpreter`` is registered with ``__cxa_atexit``: it runs before the library's
    statics, and both later releases find an empty pointer. Once per library file (and one look-up per
    resources folder: an instantiation from a folder already fixed searches nothing); Linux only.
    Returns True if the fix is (now or already) registered for that library.
    """
    import ctypes
    import os
    import sys

    if not resources or not sys.platform.startswith("linux"):
        return False
    if resources in _FIXED_RESOURCES:
        return True
    libs = sorted((Path(resources).parent / "binaries" / "x86_64-linux").glob("*.so"))
    if len(libs) != 1:
        return False     # e.g. the build's dummy instance (no binaries folder)
    key = str(libs[0].resolve())
    if key in _FIXED_LIBRARIES:
        _FIXED_RESOURCES.add(resources)
        return True
    try:
        lib = ctypes.CDLL(key, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        finalize = ctypes.cast(lib.finalizePythonInterpreter, ctypes.c_void_p)
        cxa_atexit = ctypes.CDLL(None).__cxa_atexit
    except (OSError, AttributeError):
        return False     # not loaded by this process
    cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    cxa_atexit.restype = ctypes.c_int
    if cxa_atexit(finalize, None, None) != 0:
        return False
    _FIXED_LIBRARIES.add(key)
    _FIXED_RESOURCES.add(resources)
    return True


_PY_TYPES = {VarType.Real: Float64, VarType.Integer: Int32, VarType.Boolean: Boolean, VarType.String: String}


@with_typed_callbacks
class InterfaceSlave(SlaveCore, Fmi3Slave):
    """Base class of every project FMU built for FMI 3.0 (see :class:`core.SlaveCore`)."""

    FMI = "fmi3"
    TYPE_NAMES = TYPE_NAMES
    EXTRA_GET_EXPR = MappingProxyType({TIME_VR: (VarType.Real, "float(s.time)", None)})
    vars = DeferredRegistry()   # pythonfmu3's registry, filled on first use

    def __init__(self, **kwargs):
        Fmi3Slave.__init__(self, **kwargs)
        self.time = _ASSUMED_START
        self._started = False
        self.exit_fix = fix_exit_of(self.resources)
        self._init_interface()

    @classmethod
    def _fmi_layout(cls, variables) -> tuple[FmiVariable, ...]:
        return fmi3_layout(variables)

    def _register_fmi(self, layout) -> None:
        self.register_variable(Float64(TIME, causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, getter=lambda: self.time,
                                       description="simulation time", unit="s"))
        for fv in layout:
            v = fv.members[0]
            kwargs: dict[str, Any] = dict(causality=Fmi3Causality[v.causality.name],
                                          variability=Fmi3Variability[v.variability.name])
            if v.initial is not None:
                kwargs["initial"] = Fmi3Initial[v.initial.name]
            if fv.is_array:
                attr = binding(v.name).attr
                kwargs.update(dimensions=[Dimension(start=str(fv.size))],
                              getter=lambda _a=attr: getattr(self, _a).tolist(),
                              description=_array_description(fv.members))
            else:
                kwargs.update(getter=functools.partial(self._accessors[v.name][0], self),
                              description=v.description or None)
            if v.type == VarType.Real and v.unit:
                kwargs["unit"] = v.unit
            # setters: the host's values never reach pythonfmu3's own setters (set_* below go to the core)
            self.register_variable(_PY_TYPES[v.type](fv.name, **kwargs), nested=False)

    def _base_get(self, kind: VarType, vrs) -> list:
        return _BASE_GETTERS[kind](self, vrs)

    def _refused(self) -> Fmi3StepResult:
        return _ERROR

    def report_error(self, msg: str) -> None:
        """Log ``msg`` with status fmi3Error (pythonfmu3 delivers it whatever loggingOn says)."""
        self.log(msg, Status.error)

    # -- the FMI 3 callbacks ----------------------------------------------------------------------------
    def enter_initialization_mode(self):
        self.setup_experiment(_ASSUMED_START)   # pythonfmu3 never calls it (it drops the start time)
        SlaveCore.enter_initialization_mode(self)

    def do_step(self, current_time, step_size):
        if not self._started:
            self._started = True
            if current_time != _ASSUMED_START and "<start>" not in self._problems:
                self._problems["<start>"] = (
                    f"fmi3DoStep(t={current_time!r}): the first step must start at t = {_ASSUMED_START!r}: "
                    "pythonfmu3 0.3.4 does not pass fmi3EnterInitializationMode's startTime to the FMU, "
                    f"which therefore initialised for t = {_ASSUMED_START!r}")
        result = self._do_step(current_time, step_size)
        if result is True:
            self.time = current_time + step_size
            return _OK
        return _DISCARD if result is False else result

    # set_float64, set_int32 ... get_string: core.with_typed_callbacks

    def _no_variables_of(self, call: str, vrs, blank) -> list:
        msg = f"{call}({list(vrs)}): this FMU has no variables of that type"
        self._problems[f"<{call}>"] = msg
        self.report_error(msg)
        return [blank] * len(vrs)

    def get_int64(self, vrs):
        return self._no_variables_of("fmi3GetInt64", vrs, 0)

    def get_uint64(self, vrs):
        import ctypes   # (pythonfmu3 itself imports it; expects c_uint64 values)
        return [ctypes.c_uint64(v) for v in self._no_variables_of("fmi3GetUInt64", vrs, 0)]

    def set_int64(self, vrs, values):
        self._no_variables_of("fmi3SetInt64", vrs, 0)

    def set_uint64(self, vrs, values):
        self._no_variables_of("fmi3SetUInt64", vrs, 0)

    # -- FMU state: the core's, plus time --------------------------------------------------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        state = SlaveCore._get_fmu_state(self)
        state["<time>"] = self.time
        state["<started>"] = self._started
        return state

    def _set_fmu_state(self, state: Mapping[str, Any]) -> None:
        SlaveCore._set_fmu_state(self, state)
        self.time = float(state.get("<time>", self.time))
        self._started = bool(state.get("<started>", True))


# What do_step returns: a result object, not a bool -- the wrapper looks for the attributes ``status``
# and ``terminateSimulation`` on it, and a failing attribute look-up on True costs an exception each step.
_OK = Fmi3StepResult(status=Status.ok)
_DISCARD = Fmi3StepResult(status=Status.discard)
_ERROR = Fmi3StepResult(status=Status.error)

_BASE_GETTERS = {VarType.Real: Fmi3Slave.get_float64, VarType.Integer: Fmi3Slave.get_int32,
                 VarType.Boolean: Fmi3Slave.get_boolean, VarType.String: Fmi3Slave.get_string}
