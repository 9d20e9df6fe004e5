"""Paths that every FMU can be handed: extraction roots and folder names, and the resource URI.

FMI 2.0 passes an FMU its ``resources`` folder as a ``file:`` URI. fmpy builds it with
``pathlib.Path.as_uri()``, which percent-encodes every byte outside ``A-Z a-z 0-9 _ . - ~ /``
(``ü`` -> ``%C3%BC``, ``%`` -> ``%25``, ``#`` -> ``%23``, a space -> ``%20``). pythonfmu 0.7.0's
``fmi2Instantiate`` decodes such a URI by removing ``file://`` and replacing ``%20`` by a space,
nothing else; any other escape gives it a folder that does not exist, and it then crashes the host
process (SIGSEGV in ``createInstance``). Two defences:

* nothing of the user's own paths reaches an FMU when it can be avoided: extraction folders are
  named from a sanitised FMU name and the content hash (:func:`safe_name`), under a root whose path
  has only :data:`SAFE_CHARS` (:func:`safe_temp_root` falls back from an unsafe ``$TMPDIR``);
* where an FMU must be loaded from a folder outside that set (an explicit work folder), a pythonfmu
  FMU gets its URI in the one form pythonfmu decodes (:func:`resource_uri`: ``file://`` + the path,
  spaces as ``%20``); a path pythonfmu cannot decode at all (one containing ``%20`` itself) is refused
  with a message instead of a crash.
"""
from __future__ import annotations

import os
import re
import sys
import tempfile
from pathlib import Path

from .errors import ConfigurationError

#: characters a path may have for every FMU to decode its resource URI (no space, no escapes)
SAFE_CHARS = "A-Za-z0-9_./-"
_UNSAFE = re.compile(f"[^{SAFE_CHARS}]")
_URI_UNESCAPED = re.compile(r"[^A-Za-z0-9_.~/ -]")   # what as_uri() leaves alone, plus the space
_NOTED: set = set()


def is_safe_path(path) -> bool:
    """True if ``str(path)`` has only :data:`SAFE_CHARS`."""
    return _UNSAFE.search(str(path)) is None


def safe_name(name: str, limit: int = 48) -> str:
    """``name`` with every character outside :data:`SAFE_CHARS` (and '/') replaced by '_', at most
    ``limit`` characters, never empty or starting with a dot."""
    out = _UNSAFE.sub("_", name).replace("/", "_")[:limit].lstrip(".")
    return out or "fmu"


def safe_temp_root() -> Path:
    """The folder for temporary FMU extractions: ``tempfile.gettempdir()`` if its path is safe, else
    the first safe, writable one of /tmp and /var/tmp (noted once on stderr). If none is, the unsafe
    one is used and :func:`resource_uri` covers pythonfmu FMUs."""
    tmp = Path(tempfile.gettempdir())
    if is_safe_path(tmp):
        return tmp
    for cand in (Path("/tmp"), Path("/var/tmp")):
        if cand.is_dir() and os.access(cand, os.W_OK | os.X_OK) and is_safe_path(cand.resolve()):
            if str(tmp) not in _NOTED:
                _NOTED.add(str(tmp))
                print(f"auv-cosim: note: the temporary folder {str(tmp)!r} has characters some FMUs cannot "
                      f"decode in their resource path; FMUs are extracted under {str(cand)!r} instead",
                      file=sys.stderr)
            return cand
    return tmp


def is_pythonfmu(unzip_dir) -> bool:
    """An FMU built with pythonfmu (its resources hold ``slavemodule.txt``)."""
    return os.path.isfile(os.path.join(unzip_dir, "resources", "slavemodule.txt"))


def resource_uri(unzip_dir) -> str:
    """The resource URI to instantiate the FMU extracted in ``unzip_dir`` with.

    The standard form (``Path.as_uri()``, what fmpy passes) except for a pythonfmu FMU whose path has
    characters that form would escape beyond a space: then ``file://`` + the absolute path with
    spaces as ``%20``, the form pythonfmu 0.7.0 decodes (fmus/README.md). A path containing ``%20``
    itself cannot be told apart from an escaped space there, so it is a ConfigurationError."""
    res = Path(os.path.abspath(unzip_dir), "resources")
    text = str(res)
    if not is_pythonfmu(unzip_dir) or not _URI_UNESCAPED.search(text):
        return res.as_uri()
    if "%20" in text:
        raise ConfigurationError(f"the FMU extracted in {str(unzip_dir)!r} is a pythonfmu FMU, which cannot be "
                                 "loaded from a path containing '%20' (pythonfmu 0.7.0 decodes it as a space); "
                                 "use another folder", "FMU location")
    return "file://" + text.replace(" ", "%20")
