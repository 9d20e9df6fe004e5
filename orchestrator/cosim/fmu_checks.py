"""Checks that an extracted FMU can be loaded here, reported as problems instead of tracebacks.

What ``auv-cosim validate`` reports about an archive, the master reports before loading it: no
``modelDescription.xml``, one that is not well-formed XML, an FMI version other than those the
master runs, no co-simulation interface, no binary for this platform. And a start or parameter
value that does not fit its variable's type names the component, the variable, the value and the
type.
"""
from __future__ import annotations

import importlib.util
import zipfile
from pathlib import Path

from fmpy import platform, platform_tuple, sharedLibraryExtension
from lxml import etree

from .errors import ConfigurationError
from .interface import read_interface
from .system import coerce_value

#: FMI versions the master steps
SUPPORTED_FMI_VERSIONS = ("2.0", "3.0")


def binary_path(unzip_dir, model_identifier: str, fmi_version: str = "2.0") -> Path:
    """Where fmpy looks for the FMU's shared library on this platform (FMI 3.0: the platform tuple)."""
    folder = platform_tuple if str(fmi_version).startswith("3") else platform
    return Path(unzip_dir, "binaries", folder, model_identifier + sharedLibraryExtension)


def _fmi_version(fmu, unzip_dir) -> str | None:
    """The ``fmiVersion`` attribute of the model description's root element."""
    if unzip_dir is None:
        with zipfile.ZipFile(fmu) as zf:
            data = zf.read("modelDescription.xml")
    else:
        data = Path(unzip_dir, "modelDescription.xml").read_bytes()
    return etree.fromstring(data).get("fmiVersion")     # lxml: the parser fmpy uses (no second one loaded)


def read_checked_interface(name: str, fmu, unzip_dir=None):
    """:func:`.interface.read_interface` -> ((model description, variables), []), or (None, problems).

    ``unzip_dir``: the extracted folder (then the binary for this platform is required too); without
    it the archive ``fmu`` is read. ``name`` is the component; every problem names it and the file."""
    where = f"component {name!r}: FMU {str(fmu)!r}"
    key = _folder_key(unzip_dir)
    if key is not None and key in _FOLDERS_OK:     # checked before in this process, unchanged since
        return read_interface(fmu, unzip_dir), []
    if unzip_dir is None:
        try:
            with zipfile.ZipFile(fmu) as zf:
                has_md = "modelDescription.xml" in zf.namelist()
        except (OSError, zipfile.BadZipFile) as exc:
            return None, [f"{where} is not a readable zip archive ({exc})"]
    else:
        has_md = Path(unzip_dir, "modelDescription.xml").is_file()
    if not has_md:
        return None, [f"{where} has no modelDescription.xml (not an FMU, or a damaged one)"]
    try:
        version = _fmi_version(fmu, unzip_dir)   # first: fmpy parses by version and fails obscurely
        if version not in SUPPORTED_FMI_VERSIONS:
            return None, [f"{where} is an FMI {version} FMU; the master runs FMI "
                          f"{' / '.join(SUPPORTED_FMI_VERSIONS)} co-simulation FMUs"]
        md, variables = read_interface(fmu, unzip_dir)
    except Exception as exc:  # noqa: BLE001 -- lxml, fmpy and ValueError messages alike
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return None, [f"{where}: its modelDescription.xml cannot be read ({type(exc).__name__}: {msg})"]
    if md.coSimulation is None:
        return None, [f"{where} does not support co-simulation"]
    if unzip_dir is not None:
        lib = binary_path(unzip_dir, md.coSimulation.modelIdentifier, version)
        if not lib.is_file():
            folder = Path(unzip_dir, "binaries")
            have = sorted(p.name for p in folder.iterdir()) if folder.is_dir() else []
            return None, [f"{where} has no binary for this platform ({lib.parent.name}: binaries/{lib.parent.name}/{lib.name}); "
                          f"it has {', '.join(have) if have else 'no binaries'}"]
    if unzip_dir is not None:
        problem = _python_problem(unzip_dir)
        if problem:
            return None, [f"{where}: {problem}"]
    if key is not None:
        if len(_FOLDERS_OK) > 256:
            _FOLDERS_OK.clear()
        _FOLDERS_OK.add(key)
    return (md, variables), []


_FOLDERS_OK: set = set()   # extracted folders that passed, by their modelDescription's path and stat


def _folder_key(unzip_dir):
    """(path, size, mtime, inode, ctime) of the folder's modelDescription.xml, or None."""
    if unzip_dir is None:
        return None
    probe = Path(unzip_dir, "modelDescription.xml")
    try:
        st = probe.stat()
    except OSError:
        return None
    return (str(probe), st.st_size, st.st_mtime_ns, st.st_ino, st.st_ctime_ns)


_COMPILES: dict = {}    # (source path, size, mtime) -> problem or None, per process


def _python_problem(unzip_dir) -> str | None:
    """For a pythonfmu FMU: a Python source under ``resources`` that does not compile, or a missing
    slave module. pythonfmu 0.7.0's fmi2Instantiate does not survive a failed import of its slave
    (it releases a module it does not own: the host crashes), so this is found before it is called.
    A source whose bytecode was compiled at extraction (the cache) costs one stat."""
    res = Path(unzip_dir, "resources")
    listed = res / "slavemodule.txt"
    if not listed.is_file():
        return None
    name = listed.read_text().strip()
    if not (res / f"{name}.py").is_file():
        return f"its slavemodule.txt names {name!r}, but resources/{name}.py is missing"
    for src in sorted(res.rglob("*.py")):
        st = src.stat()
        key = (str(src), st.st_size, st.st_mtime_ns)
        if key not in _COMPILES:
            pyc = Path(importlib.util.cache_from_source(str(src)))
            try:
                fresh = pyc.stat().st_mtime_ns >= st.st_mtime_ns
            except OSError:
                fresh = False
            problem = None
            if not fresh:
                try:
                    compile(src.read_bytes(), str(src), "exec", dont_inherit=True)
                except (SyntaxError, ValueError) as exc:
                    where = f"line {getattr(exc, 'lineno', '?')}: " if getattr(exc, "lineno", None) else ""
                    problem = (f"its Python source {src.relative_to(Path(unzip_dir)).as_posix()} does not compile "
                               f"({where}{getattr(exc, 'msg', exc)}); pythonfmu would crash loading it")
            _COMPILES[key] = problem
        if _COMPILES[key]:
            return _COMPILES[key]
    return None


def checked_value(name: str, variable, value):
    """``value`` converted for ``variable``; one that does not fit (a string for a number, 2 for a
    Boolean, 1.5 for an Integer) raises ConfigurationError naming the component, the variable, the
    value and the type."""
    numeric = variable.type in ("Real", "Integer", "Boolean", "Enumeration")
    try:
        if numeric and (isinstance(value, (str, bytes)) or (variable.type == "Boolean" and value not in (0, 1))):
            raise TypeError(value)
        return coerce_value(value, variable.type)
    except (TypeError, ValueError, OverflowError):
        raise ConfigurationError(f"component {name!r}: {variable.name} = {value!r} is not a valid "
                                 f"{variable.type} value", "system") from None
