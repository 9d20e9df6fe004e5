"""The module every FMU's ``slave.py`` imports: ``from auvcosim.fmus.interface import Var, InterfaceSlave``.

Here, in the host, it is the FMI 2.0 adapter (:mod:`auvcosim.fmus.fmi2`, the default standard), so a slave
class can be instantiated and tested in-process. Inside a built FMU this name is the adapter of the FMU's
standard: the build stages ``fmi2.py`` or ``fmi3.py`` as the FMU's private ``interface`` module, beside the
version-neutral ``core.py`` (see fmus/README.md). A slave is therefore written once for both standards.
"""
from auvcosim.fmus.fmi2 import (PYTHONFMU_EXIT_FIX, STANDARD, Binding, Causality, Initial, InterfaceError,
                                InterfaceSlave, LazyArray, Status, Var, Variability, VarType, array_vars, attrsetter, binding,
                                check_interface, check_value, default_initial, has_start, interface_table,
                                output_dependencies, real_params)
from auvcosim.fmus.core import ADAPTER_EXPORTS, START_OVERRIDES, read_start_overrides, with_starts

__all__ = ["STANDARD", "Status", "InterfaceSlave", "PYTHONFMU_EXIT_FIX", "START_OVERRIDES", "with_starts",
           "read_start_overrides", *ADAPTER_EXPORTS]
