"""What the FMUs declare and whether a system fits them: the interface cache, the checks of a
system description against the interfaces, and the causal (Gauss-Seidel) order."""
from __future__ import annotations

import threading
from pathlib import Path
from typing import Mapping

from fmpy import read_model_description

from . import standards
from .errors import ConfigurationError
from .extraction import archive_digest
from .system import STRING, System

_INTERFACES: dict = {}   # archive digest, or (path, device, inode, size, mtime, ctime) of a folder's file -> (md, variables)
_INTERFACES_LOCK = threading.Lock()


def read_interface(fmu_path, unzip_dir=None):
    """(model description, {name: ScalarVariable}) of an FMU file or extracted folder.

    Parsed once per process and content: an archive's result is kept under its SHA-256
    (:func:`.extraction.archive_digest`, itself computed once per file version), so the same FMU
    copied elsewhere -- e.g. each extraction of an SSP -- is not parsed again and a rebuilt one is; a
    folder's under the path, device, inode, size and times of its ``modelDescription.xml`` (the path
    not resolved, which cost ~30 us: device and inode name the file). Callers must treat both
    as read-only (the master does). The variables of an FMI 3.0 FMU carry the FMI 2.0 type names
    (``standards.read_types_as_fmi2``)."""
    src = Path(unzip_dir or fmu_path)
    try:
        if src.is_dir():
            probe = src / "modelDescription.xml"
            st = probe.stat()
            key = (str(probe), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
        else:
            key = ("archive", archive_digest(src))
    except OSError:
        key = None   # let fmpy report the missing file
    hit = _INTERFACES.get(key) if key is not None else None
    if hit is not None:
        return hit
    md = read_model_description(str(src), validate=False)
    if standards.fmi_version(md) == 3:
        standards.read_types_as_fmi2(md)
    out = (md, {v.name: v for v in md.modelVariables})
    if key is not None:
        with _INTERFACES_LOCK:
            if len(_INTERFACES) > 256:
                _INTERFACES.clear()
            _INTERFACES[key] = out
    return out

def check_system(system: System, interfaces: Mapping[str, dict] | None = None) -> list[str]:
    """Every problem of a system description (and of its interfaces, when given), as strings."""
    problems = []
    names = [c.name for c in system.components]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        problems.append(f"duplicate component names {dup}")
    for c in system.components:
        if not Path(c.fmu).is_file():
            problems.append(f"component {c.name!r}: FMU file {c.fmu!r} does not exist")
    known = set(names)
    seen_inputs = {}
    for conn in system.connections:
        for end, role in ((conn.start, "start"), (conn.end, "end")):
            if end[0] not in known:
                problems.append(f"connection {conn}: {role} component {end[0]!r} does not exist")
        if conn.end in seen_inputs:
            problems.append(f"input {conn.end[0]}.{conn.end[1]} is connected twice ({seen_inputs[conn.end]} and {conn})")
        seen_inputs[conn.end] = conn
        if interfaces is None or conn.start[0] not in interfaces or conn.end[0] not in interfaces:
            continue
        src = interfaces[conn.start[0]].get(conn.start[1])
        dst = interfaces[conn.end[0]].get(conn.end[1])
        if src is None:
            problems.append(f"connection {conn}: {conn.start[0]} has no variable {conn.start[1]!r}")
        elif src.causality != "output":
            problems.append(f"connection {conn}: {conn.start[0]}.{conn.start[1]} has causality "
                            f"{src.causality!r}, expected 'output'")
        if dst is None:
            problems.append(f"connection {conn}: {conn.end[0]} has no variable {conn.end[1]!r}")
        elif dst.causality != "input":
            problems.append(f"connection {conn}: {conn.end[0]}.{conn.end[1]} has causality "
                            f"{dst.causality!r}, expected 'input'")
        if src is not None and dst is not None and src.type != dst.type:
            problems.append(f"connection {conn}: type {src.type} does not match {dst.type}")
        if src is not None and src.type == STRING and conn.has_link_effect:
            problems.append(f"connection {conn}: a link effect on a String connection is not supported "
                            "(only Real, Integer and Boolean samples are delayed or dropped)")
    if interfaces is not None:
        for c in system.components:
            iface = interfaces.get(c.name)
            if iface is None:
                continue
            for pname in c.parameters:
                v = iface.get(pname)
                if v is None:
                    problems.append(f"component {c.name!r}: no variable {pname!r} to set")
                elif v.causality not in ("parameter", "input") or v.variability == "constant":
                    problems.append(f"component {c.name!r}: {pname!r} has causality {v.causality!r} and "
                                    f"variability {v.variability!r}; only parameters and inputs can be set")
    if system.order is not None:
        order = list(system.order)
        missing = [n for n in names if n not in order]
        extra = [n for n in order if n not in known]
        twice = sorted({n for n in order if order.count(n) > 1})
        if missing:
            problems.append(f"Gauss-Seidel order {order} does not cover components {missing}")
        if extra:
            problems.append(f"Gauss-Seidel order names unknown components {extra}")
        if twice:
            problems.append(f"Gauss-Seidel order lists {twice} more than once")
    return problems


def causal_order(system: System, feedthrough: Mapping[str, bool] | None = None) -> list[str]:
    """A Gauss-Seidel order: the given one, else a topological order of the connection graph.

    Every connection orders its source before its destination. A loop is broken at an FMU without
    direct feedthrough (``feedthrough[name] is False``): among those in the remaining graph, the one
    whose release lets the most components be scheduled goes first (its inputs then come from the
    previous step). Ties follow the order of ``components``.
    """
    if system.order is not None:
        return list(system.order)
    names = [c.name for c in system.components]
    feed = feedthrough or {}
    preds = {n: set() for n in names}
    for conn in system.connections:
        a, b = conn.start[0], conn.end[0]
        if a != b and a in preds and b in preds:
            preds[b].add(a)

    def schedule(done: list, released: set) -> list:
        order = list(done)
        progress = True
        while progress:
            progress = False
            for n in names:
                if n not in order and (n in released or preds[n] <= set(order)):
                    order.append(n)
                    progress = True
                    break
        return order

    order, released = schedule([], set()), set()
    while len(order) < len(names):
        candidates = [n for n in names if n not in order and feed.get(n, True) is False]
        if not candidates:
            cyc = [n for n in names if n not in order]
            raise ConfigurationError(f"algebraic loop among {cyc}: every FMU in it has direct feedthrough; "
                                     "give the Gauss-Seidel order explicitly")
        best = max(candidates, key=lambda c: (len(schedule(order, released | {c})), -names.index(c)))
        released.add(best)
        order = schedule(order, released)
    return order


def has_feedthrough(md) -> bool:
    """False when the modelDescription declares every output independent of every input."""
    outs = md.outputs
    if not outs:
        return False
    inputs = {id(v) for v in md.modelVariables if v.causality == "input"}
    for o in outs:
        if o.dependencies is None:
            return True
        if any(id(d) in inputs for d in o.dependencies):
            return True
    return False
