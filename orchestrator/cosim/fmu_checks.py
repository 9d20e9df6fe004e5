"""Checks that an extracted FMU can be loaded here, reported as problems instead of tracebacks.

What ``auv-cosim validate`` reports about an archive, the master reports before loading it: no
``modelDescription.xml``, one that is not well-formed XML, an FMI version other than those the
master runs, no co-simulation interface, no binary for this platform. And a start or parameter
value that does not fit its variable's type names the component, the variable, the value and the
type.
"""
from __future__ import annotations

import os
from pathlib import Path

#: FMI versions the master steps
SUPPORTED_FMI_VERSIONS = ("2.0",)


def binary_path(unzip_dir, model_identifier: str) -> Path:
    """Where fmpy looks for the FMU's shared library on this platform."""
    from fmpy import platform, sharedLibraryExtension

    return Path(unzip_dir, "binaries", platform, model_identifier + sharedLibraryExtension)


def read_checked_interface(name: str, fmu, unzip_dir, read_interface):
    """``read_interface(fmu, unzip_dir)`` -> (model description, variables), or (None, problems).

    ``name`` is the component; every problem string names it and the FMU file."""
    where = f"component {name!r}: FMU {str(fmu)!r}"
    md_file = Path(unzip_dir, "modelDescription.xml")
    if not md_file.is_file():
        return None, [f"{where} has no modelDescription.xml (not an FMU, or a damaged one)"]
    try:
        md, variables = read_interface(fmu, unzip_dir)
    except Exception as exc:  # noqa: BLE001 -- lxml, fmpy and ValueError messages alike
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return None, [f"{where}: its modelDescription.xml cannot be read ({type(exc).__name__}: {msg})"]
    problems = []
    version = getattr(md, "fmiVersion", None)
    if version not in SUPPORTED_FMI_VERSIONS:
        problems.append(f"{where} is an FMI {version} FMU; the master runs FMI "
                        f"{' / '.join(SUPPORTED_FMI_VERSIONS)} co-simulation FMUs")
        return None, problems
    if md.coSimulation is None:
        return None, [f"{where} does not support co-simulation"]
    lib = binary_path(unzip_dir, md.coSimulation.modelIdentifier)
    if not lib.is_file():
        have = sorted(p.name for p in Path(unzip_dir, "binaries").iterdir()) if Path(unzip_dir, "binaries").is_dir() else []
        from fmpy import platform

        problems.append(f"{where} has no binary for this platform ({platform}: "
                        f"binaries/{platform}/{lib.name}); it has {', '.join(have) if have else 'no binaries'}")
        return None, problems
    return (md, variables), []


def coerce_value(name: str, variable, value, coerce):
    """``coerce(value, variable.type)``; a value that does not fit raises ConfigurationError naming the
    component, the variable, the value and the type."""
    from .errors import ConfigurationError

    numeric = variable.type in ("Real", "Integer", "Boolean", "Enumeration")
    try:
        if numeric and (isinstance(value, (str, bytes)) or (variable.type == "Boolean" and value not in (0, 1))):
            raise TypeError(value)
        return coerce(value, variable.type)
    except (TypeError, ValueError, OverflowError):
        raise ConfigurationError(f"component {name!r}: {variable.name} = {value!r} is not a valid "
                                 f"{variable.type} value", "system") from None
