"""Does an FMU's content belong to its modelDescription? Checks for ``auv-cosim validate`` and the loaders.

What "the GUID matches" means here. In a C FMU the GUID is compiled into the binary, and
``fmi2Instantiate`` refuses a different one. A pythonfmu 0.7.0 binary is generic (the same
``libpythonfmu-export.so`` in every FMU) and does not check the GUID at all, so the binary cannot
disagree with anything; what runs is the Python code under ``resources/``. For the FMUs built by
:mod:`auvcosim.fmus.build`, the GUID is ``uuid5(namespace, "<fmu>:<source hash>")`` and the build record
``resources/auvcosim_build.json`` names the source hash, the slave module ``fmu_<fmu>_<hash12>`` and its
private package ``fmu_<fmu>_<hash12>_lib``. An FMU is consistent when all of these agree:

* ``modelDescription.xml`` guid == the record's guid == uuid5 of the record's fmu name and source hash;
* the record's model_identifier == the modelDescription's CoSimulation modelIdentifier;
* the record's slave module is ``fmu_<fmu>_<first 12 hex of the source hash>``, ``resources/slavemodule.txt``
  names it, ``resources/<module>.py`` and the package folder exist;
* if the record lists file digests (``files``: {path: sha256}), every listed file has that digest.

So an FMU whose modelDescription was swapped for another build's (or edited), whose record was
edited, or whose code was replaced by another version's module, is reported. (Without file digests,
code edited *in place* under the same module name is not detected: the record does not carry them yet.)

For every FMU, ours or not: the modelDescription parses and has a guid, the co-simulation binary for
this platform exists (or the FMU ships sources), and a pythonfmu FMU's slave module exists.

Trust model: these checks catch mistakes (a stale or mixed-up FMU), not an attacker -- anyone who can
edit an FMU can make all of it consistent. An FMU runs arbitrary native and Python code with the
rights of the host process: run only FMUs you trust.
"""
from __future__ import annotations

import hashlib
import json
import uuid
import zipfile
from pathlib import Path
from typing import Iterable, Mapping

from .errors import ConfigurationError
from .extraction import archive_digest

BUILD_RECORD = "resources/auvcosim_build.json"
SLAVE_MODULE_FILE = "resources/slavemodule.txt"


class _Tree:
    """Read-only access to the files of an FMU archive or an extracted folder."""

    def __init__(self, path: Path):
        self.path = path
        self.zip = None
        if path.is_file():
            self.zip = zipfile.ZipFile(path)
            self.names = set(self.zip.namelist())
        else:
            self.names = {p.relative_to(path).as_posix() for p in path.rglob("*") if p.is_file()}

    def has(self, name: str) -> bool:
        return name in self.names

    def has_dir(self, prefix: str) -> bool:
        prefix = prefix.rstrip("/") + "/"
        return any(n.startswith(prefix) for n in self.names)

    def read(self, name: str) -> bytes:
        if self.zip is not None:
            return self.zip.read(name)
        return (self.path / name).read_bytes()

    def close(self):
        if self.zip is not None:
            self.zip.close()


_GUID_RULE: list = [None]   # the uuid namespace of the builder that writes build records (see register_guid_namespace)
_MODULE_RULE: list = [None]  # the builder's slave-module name of (fmu, source hash), or None (see there)


def register_guid_namespace(namespace: uuid.UUID | None, slave_module=None) -> None:
    """Tell the core how the builder of the build records derives a GUID: ``uuid5(namespace, "<fmu>:<hash>")``.

    The builder lives above the core (``auvcosim.fmus.build``), so the core does not import it: the floor that
    uses those FMUs registers the namespace (``auvcosim.orchestrator.auv`` does on import). Without one, a build
    record's GUID is still compared with the modelDescription's, but not recomputed from its source hash.
    ``slave_module(fmu, digest)``: the builder's name of the slave module (default ``fmu_<fmu>_<hash12>``).
    """
    _GUID_RULE[0] = namespace
    _MODULE_RULE[0] = slave_module


def _guid_namespace():
    return _GUID_RULE[0]


def check_fmu_integrity(path) -> list[str]:
    """Every inconsistency of the FMU at ``path`` (a ``.fmu`` file or an extracted folder), as strings.

    An empty list means consistent. The checks are described in the module docstring. An archive's
    answer is kept per process under its content (SHA-256), its file name and the registered GUID
    rule: the same bytes are not checked twice (each extraction of an SSP copies its FMUs anew).
    """
    path = Path(path)
    if not path.exists():
        return [f"{path.name}: FMU {str(path)!r} does not exist"]
    if not path.is_file():
        return _check_fmu_integrity(path)
    try:
        key = (archive_digest(path), path.name, _guid_namespace())
    except OSError as exc:
        return [f"{path.name}: cannot open the FMU: {exc}"]
    hit = _CHECKED.get(key)
    if hit is None:
        hit = tuple(_check_fmu_integrity(path))
        if len(_CHECKED) > 256:
            _CHECKED.clear()
        _CHECKED[key] = hit
    return list(hit)


_CHECKED: dict = {}   # (archive digest, file name, GUID rule) -> the problems found


def _check_fmu_integrity(path: Path) -> list[str]:
    from fmpy import platform, platform_tuple, sharedLibraryExtension
    from fmpy.model_description import read_model_description

    label = path.name
    try:
        tree = _Tree(path)
    except (OSError, zipfile.BadZipFile) as exc:
        return [f"{label}: cannot open the FMU: {exc}"]
    problems: list[str] = []
    try:
        if not tree.has("modelDescription.xml"):
            return [f"{label}: has no modelDescription.xml"]
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as exc:  # noqa: BLE001 -- fmpy raises plain exceptions for bad XML
            return [f"{label}: modelDescription.xml cannot be read: {exc}"]
        guid = md.guid or ""
        if not guid:
            problems.append(f"{label}: modelDescription.xml has no guid")
        if md.coSimulation is None:
            return problems + [f"{label}: does not support co-simulation"]
        mi = md.coSimulation.modelIdentifier
        folder = platform_tuple if str(md.fmiVersion).startswith("3") else platform  # FMI 3: x86_64-linux
        binary = f"binaries/{folder}/{mi}{sharedLibraryExtension}"
        if not tree.has(binary) and not tree.has_dir("sources"):
            problems.append(f"{label}: no binary {binary} for this platform (modelIdentifier {mi!r}) and no sources")
        slave_module = None
        if tree.has(SLAVE_MODULE_FILE):   # a pythonfmu FMU
            slave_module = tree.read(SLAVE_MODULE_FILE).decode("utf-8", "replace").strip().splitlines()[0:1]
            slave_module = slave_module[0].strip() if slave_module else ""
            if not slave_module or not tree.has(f"resources/{slave_module}.py"):
                problems.append(f"{label}: {SLAVE_MODULE_FILE} names the slave module {slave_module!r}, but "
                                f"resources/{slave_module}.py is missing")
        if tree.has(BUILD_RECORD):
            problems += _check_record(label, tree, guid, mi, slave_module)
    finally:
        tree.close()
    return problems


def _check_record(label: str, tree: _Tree, guid: str, mi: str, slave_module: str | None) -> list[str]:
    try:
        rec = json.loads(tree.read(BUILD_RECORD))
        if not isinstance(rec, dict):
            raise ValueError("not a JSON object")
    except ValueError as exc:
        return [f"{label}: {BUILD_RECORD} is not a valid build record: {exc}"]
    problems = []
    missing = [k for k in ("fmu", "guid", "source_hash", "slave_module", "package", "model_identifier")
               if not isinstance(rec.get(k), str)]
    if missing:
        return [f"{label}: {BUILD_RECORD} lacks {', '.join(missing)}"]
    name, digest = rec["fmu"], rec["source_hash"]
    if rec["guid"] != guid:
        problems.append(f"{label}: modelDescription guid {guid!r} does not match the build record's guid "
                        f"{rec['guid']!r} (the modelDescription belongs to another build)")
    ns = _guid_namespace()
    if ns is not None:
        expected = str(uuid.uuid5(ns, f"{name}:{digest}"))
        if rec["guid"] != expected:
            problems.append(f"{label}: the build record's guid {rec['guid']!r} is not the guid of its source hash "
                            f"{digest[:12]}... ({expected!r})")
    if rec["model_identifier"] != mi:
        problems.append(f"{label}: modelIdentifier {mi!r} does not match the build record's "
                        f"{rec['model_identifier']!r}")
    want_module = (_MODULE_RULE[0] or (lambda fmu, h: f"fmu_{fmu}_{h[:12]}"))(name, digest)
    if rec["slave_module"] != want_module:
        problems.append(f"{label}: the build record's slave module {rec['slave_module']!r} is not the module of its "
                        f"source hash ({want_module!r})")
    if slave_module is not None and slave_module != rec["slave_module"]:
        problems.append(f"{label}: {SLAVE_MODULE_FILE} names {slave_module!r}, the build record "
                        f"{rec['slave_module']!r} (the code is another build's)")
    if not tree.has_dir(f"resources/{rec['package']}"):
        problems.append(f"{label}: the private package resources/{rec['package']}/ of the build record is missing")
    files = rec.get("files")
    if isinstance(files, Mapping):
        for rel, sha in sorted(files.items()):
            if not tree.has(rel):
                problems.append(f"{label}: {rel} listed in the build record is missing")
            elif hashlib.sha256(tree.read(rel)).hexdigest() != sha:
                problems.append(f"{label}: {rel} does not have the digest of the build record (modified)")
    return problems


def require_integrity(fmus: Mapping[str, object] | Iterable, what: str = "FMUs") -> None:
    """Raise :class:`ConfigurationError` listing the problems of all ``fmus`` (name -> path, or paths)."""
    items = fmus.items() if isinstance(fmus, Mapping) else ((None, p) for p in fmus)
    problems = []
    seen = set()
    for name, p in items:
        key = str(Path(p).resolve()) if Path(p).exists() else str(p)
        if key in seen:
            continue
        seen.add(key)
        prefix = f"component {name!r}: " if name is not None else ""
        problems += [prefix + msg for msg in check_fmu_integrity(p)]
    if problems:
        raise ConfigurationError(problems, what)
