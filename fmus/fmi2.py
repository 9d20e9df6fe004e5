"""FMI 2.0 adapter: the project's FMU interface (core.py) on pythonfmu 0.7.0's ``Fmi2Slave``.

``auvcosim.fmus.interface`` re-exports this module in the host; an FMI 2.0 build stages it as the FMU's
private ``interface`` module. Everything version-neutral (declarations, checks, error policy, fast
accessors, FMU state) is in :mod:`core`; here are only what pythonfmu 0.7.0 needs:

* registration of every declared variable as a pythonfmu ``Real``/``Integer``/``Boolean``/``String``
  (value reference = position in ``INTERFACE``), every host-set value going through the core's checks;
* the FMI 2 callbacks (``get_real``, ``set_real``, ``do_step`` ...) bound to the core;
* statuses: a refused or failed step returns False (fmi2Discard: 0.7.0 cannot return fmi2Error), an
  error is logged with fmi2Error, ``%`` escaped (0.7.0 passes the message as the logger's printf
  format); 0.7.0 delivers messages only to a host that instantiated with ``loggingOn=fmi2True``;
* the exit-time fix of 0.7.0's wrapper (:func:`_reset_pythonfmu_guard_at_exit`).

This module is EMBEDDED into every FMI 2.0 FMU, so it depends only on the standard library, numpy,
pythonfmu and core.py.
"""
from __future__ import annotations

import functools

from pythonfmu import Boolean, Integer, Real, String
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.enums import Fmi2Status as Status
from pythonfmu.fmi2slave import Fmi2Slave

from auvcosim.fmus.core import (ADAPTER_EXPORTS, with_typed_callbacks, Binding, Causality, DeferredRegistry, FmiVariable, Initial, InterfaceError,
                                LazyArray, SlaveCore, Var, Variability, VarType, array_vars, attrsetter, binding,
                                check_interface, check_value, default_initial, has_start, interface_table,
                                output_dependencies, real_params)

__all__ = ["STANDARD", "Status", "InterfaceSlave", "PYTHONFMU_EXIT_FIX", *ADAPTER_EXPORTS]

STANDARD = 2


def _reset_pythonfmu_guard_at_exit() -> bool:
    """Work around a use-after-free in pythonfmu 0.7.0's exit path; return True if the fix was installed.

    0.7.0's C++ wrapper keeps its interpreter guard in a static ``std::shared_ptr`` and *also* resets that
    pointer from an ``__attribute__((destructor))`` hook. At ``exit()`` the static's destructor runs first
    (it is an atexit entry), then the hook releases the already destroyed pointer a second time. The heap
    is corrupted; glibc notices later, e.g. "free(): corrupted unsorted chunks" in libgfortran's destructor
    once numpy is loaded, so a plain C host aborts at exit. The fix: register the wrapper's own exported
    ``finalizePythonInterpreter`` (a C function, no Python involved) with ``__cxa_atexit``. It is
    registered after the library's statics, so it runs before them and leaves both later releases an empty
    pointer. Idempotent; only an already loaded wrapper is touched (RTLD_NOLOAD); Linux only.
    """
    import ctypes
    import os
    import sys

    if not sys.platform.startswith("linux"):
        return False
    try:
        lib = ctypes.CDLL("libpythonfmu-export.so", mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        finalize = ctypes.cast(lib.finalizePythonInterpreter, ctypes.c_void_p)
        cxa_atexit = ctypes.CDLL(None).__cxa_atexit
    except (OSError, AttributeError):
        return False  # not inside a pythonfmu FMU (e.g. the build process)
    cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    cxa_atexit.restype = ctypes.c_int
    return cxa_atexit(finalize, None, None) == 0


PYTHONFMU_EXIT_FIX = _reset_pythonfmu_guard_at_exit()

_PY_TYPES = {VarType.Real: Real, VarType.Integer: Integer, VarType.Boolean: Boolean, VarType.String: String}


@with_typed_callbacks
class InterfaceSlave(SlaveCore, Fmi2Slave):
    """Base class of every project FMU built for FMI 2.0 (see :class:`core.SlaveCore`)."""

    FMI = "fmi2"
    TYPE_NAMES = {VarType.Real: "Real", VarType.Integer: "Integer", VarType.Boolean: "Boolean",
                  VarType.String: "String"}

    vars = DeferredRegistry()   # pythonfmu's registry, filled on first use

    def __init__(self, **kwargs):
        Fmi2Slave.__init__(self, **kwargs)
        self._init_interface()

    @classmethod
    def _fmi_layout(cls, variables) -> tuple[FmiVariable, ...]:
        # value reference = position in the declaration: pythonfmu numbers in registration order, and
        # the declared variables are the first registered (into the registry its __init__ made empty)
        return tuple(FmiVariable(i, v.name, v.type, (v,)) for i, v in enumerate(variables))

    def _register_fmi(self, layout) -> None:
        for fv in layout:
            v = fv.members[0]
            get, put = self._accessors[v.name]

            def setter(value, _v=v, _put=put):
                self._on_set(_v, value, _put)

            kwargs = dict(causality=Fmi2Causality[v.causality.name],
                          variability=Fmi2Variability[v.variability.name], getter=functools.partial(get, self),
                          setter=setter)
            if v.description:
                kwargs["description"] = v.description
            if v.initial is not None:
                kwargs["initial"] = Fmi2Initial[v.initial.name]
            self.register_variable(_PY_TYPES[v.type](v.name, **kwargs))

    def _base_get(self, kind: VarType, vrs) -> list:
        return _BASE_GETTERS[kind](self, vrs)

    def _refused(self) -> bool:
        return False   # fmi2Discard

    def report_error(self, msg: str) -> None:
        """Log ``msg`` with status fmi2Error (visible to hosts that instantiated with loggingOn)."""
        self.log(msg.replace("%", "%%"), Status.error)   # 0.7.0 uses it as a printf format

    # -- the FMI 2 callbacks ----------------------------------------------------------------------------
    do_step = SlaveCore._do_step          # (bound directly: no extra call per step)
    # set_real, set_integer ... get_string: core.with_typed_callbacks


_BASE_GETTERS = {VarType.Real: Fmi2Slave.get_real, VarType.Integer: Fmi2Slave.get_integer,
                 VarType.Boolean: Fmi2Slave.get_boolean, VarType.String: Fmi2Slave.get_string}
