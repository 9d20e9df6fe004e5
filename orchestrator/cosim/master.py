"""A generic FMI 2.0 / FMI 3.0 co-simulation master on fmpy's ``FMU2Slave`` and ``FMU3Slave``.

It knows nothing about AUVs: it loads any co-simulation FMUs, connects outputs to inputs, and
steps them at a fixed communication step h with an integer step counter (t_k = t0 + k h).

Algorithms
----------
* **Gauss-Seidel** (default): the FMUs step one after another in causal order (given, or derived
  from the connection graph). Before an FMU steps, its inputs are set from the *latest* outputs, so
  an input whose source stepped earlier in the same macro step already carries the value at
  t_{k+1}. For a discrete-time chain sensor -> observer -> controller that samples its inputs at
  the end of its step, the loop plant -> ... -> controller -> plant has one sample (h) of delay:
  the measurement at t_k produces the command applied over [t_k, t_k+1), the hardware-in-the-loop
  timing and the timing of the in-process loop.
* **Jacobi**: every FMU steps on the outputs of the previous communication point (the semantics of
  libcosim and ecos). Each FMU-to-FMU hop with direct feedthrough then costs one step h: a chain of
  n hops lags n h.

Initialisation: all instances enter initialisation mode; then, in causal order, each gets its
connected inputs from upstream outputs and exits initialisation mode, so its outputs at t0 are
valid for the next one. A final propagation sets every input before the first step.

FMI 2.0 and FMI 3.0 FMUs are stepped alike, in one system if need be (what differs is in
:mod:`standards`: function names, raw calls, instantiation); results are the same bits when the FMUs
run the same code.

Statuses: warning -> logged; discard -> the run stops cleanly (``status = 'discarded'``); error or
fatal, or an exception -> the run stops and :class:`FMUCallError` names the FMU, time, call and the
FMU's own log lines. Recorded results are kept in every case, and every instance is terminated and
freed (``finally``).
"""
from __future__ import annotations

import atexit
import contextlib
import ctypes
import enum
import functools
import hashlib
import math
import os
import shutil
import stat
import sys
import tempfile
import threading
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from . import standards
from .archive import safe_extract
from .errors import ConfigurationError, DivergenceError, FMUCallError, SimulationError

REAL, INTEGER, BOOLEAN, STRING = "Real", "Integer", "Boolean", "String"


class Algorithm(enum.Enum):
    GAUSS_SEIDEL = "gauss-seidel"
    JACOBI = "jacobi"

    @classmethod
    def parse(cls, value) -> "Algorithm":
        if isinstance(value, cls):
            return value
        try:
            return cls(str(value).lower().replace("_", "-"))
        except ValueError:
            raise ConfigurationError(f"algorithm = {value!r} is not one of {[a.value for a in cls]}") from None


@dataclass(frozen=True)
class Component:
    """One FMU instance: instance ``name``, path of the ``.fmu`` and start/parameter values."""

    name: str
    fmu: str
    parameters: Mapping[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """``start`` output (instance, variable) -> ``end`` input (instance, variable)."""

    start: tuple[str, str]
    end: tuple[str, str]

    def __str__(self) -> str:
        return f"{self.start[0]}.{self.start[1]} -> {self.end[0]}.{self.end[1]}"


@dataclass(frozen=True)
class System:
    """Components, connections and (optionally) the Gauss-Seidel order."""

    components: tuple[Component, ...]
    connections: tuple[Connection, ...] = ()
    order: tuple[str, ...] | None = None

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)

    def replace_component(self, name: str, fmu: str | None = None, parameters=None) -> "System":
        """The same system with component ``name`` swapped for another FMU (one-line swap)."""
        comps = []
        for c in self.components:
            if c.name == name:
                c = Component(name, fmu or c.fmu, c.parameters if parameters is None else parameters)
            comps.append(c)
        if name not in {c.name for c in comps}:
            raise ConfigurationError(f"no component named {name!r} (have {[c.name for c in comps]})")
        return System(tuple(comps), self.connections, self.order)


@dataclass(frozen=True)
class Experiment:
    """How to run: time span, step, algorithm, what to record, divergence bounds, pacing."""

    stop_time: float
    start_time: float = 0.0
    step_size: float = 0.5
    algorithm: Algorithm = Algorithm.GAUSS_SEIDEL
    record: tuple[tuple[str, str], ...] | None = None  # None: every output of every instance
    bounds: Mapping[tuple[str, str], float] = field(default_factory=dict)  # |value| <= bound
    check_finite: bool = True
    realtime_factor: float | None = None   # simulated s per wall s; None: as fast as possible
    logging_on: bool = True                # instantiate with loggingOn (FMU messages reach the report)
    profile: bool = False                  # time every FMI call of the step loop (CosimResult.step_profile)

    def __post_init__(self):
        object.__setattr__(self, "algorithm", Algorithm.parse(self.algorithm))
        problems = []
        for name in ("stop_time", "start_time", "step_size"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                problems.append(f"{name} = {v!r} is not a finite number")
        if not problems:
            if self.step_size <= 0:
                problems.append(f"step_size = {self.step_size!r} s must be > 0")
            if self.stop_time <= self.start_time:
                problems.append(f"stop_time = {self.stop_time!r} s must exceed start_time = {self.start_time!r} s")
        for key, bound in dict(self.bounds).items():
            if not (isinstance(key, tuple) and len(key) == 2 and all(isinstance(k, str) for k in key)):
                problems.append(f"bounds key {key!r} is not an (instance, variable) pair")
            try:
                ok = not isinstance(bound, bool) and math.isfinite(float(bound)) and float(bound) >= 0
            except (TypeError, ValueError, OverflowError):
                ok = False
            if not ok:
                problems.append(f"bound {bound!r} on {key!r} is not a finite number >= 0")
        if self.realtime_factor is not None and not (self.realtime_factor > 0):
            problems.append(f"realtime_factor = {self.realtime_factor!r} must be > 0")
        if problems:
            raise ConfigurationError(problems, "experiment")

    @property
    def n_steps(self) -> int:
        return int(math.floor((self.stop_time - self.start_time) / self.step_size + 1e-9))


@dataclass
class RealtimeStats:
    factor: float
    deadline_misses: int = 0
    max_lateness: float = 0.0
    step_time_mean: float = 0.0
    step_time_std: float = 0.0
    step_time_max: float = 0.0


@dataclass
class CosimResult:
    """Recorded values at every communication point reached (partial if the run stopped)."""

    names: list[str]            # 'instance.variable', time excluded
    time: np.ndarray            # shape (n,)
    values: np.ndarray          # shape (n, len(names))
    status: str = "ok"          # 'ok' | 'discarded' | 'error' | 'diverged'
    error: SimulationError | None = None
    logs: dict = field(default_factory=dict)   # instance -> list of log lines
    wall_time: float = 0.0
    realtime: RealtimeStats | None = None
    step_profile: dict | None = None
    abandoned: list = field(default_factory=list)  # instances not freed because their FMU returned fatal

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[:, self.names.index(name)]

    def as_dict(self) -> dict:
        out = {"time": self.time}
        out.update({n: self.values[:, i] for i, n in enumerate(self.names)})
        return out

    def write_csv(self, path) -> Path:
        """FMI cross-check CSV: time first, quoted ``"instance.variable"`` column names, 17 digits."""
        path = Path(path)
        with open(path, "w", newline="") as fh:
            fh.write(",".join(['"time"'] + [f'"{n}"' for n in self.names]) + "\n")
            for t, row in zip(self.time, self.values):
                fh.write(",".join([repr(float(t))] + [repr(float(v)) for v in row]) + "\n")
        return path


# --------------------------------------------------------------------------------------------
# Loading and checking
# --------------------------------------------------------------------------------------------

@dataclass
class _Instance:
    component: Component
    md: object
    unzip_dir: str
    variables: dict
    slave: object = None
    callbacks: object = None
    log: list = field(default_factory=list)
    instantiated: bool = False
    failed: bool = False
    fatal: bool = False
    fmi: int = 2                 # major FMI version (standards.fmi_version)


_INTERFACES: dict = {}   # (path, size, mtime, inode, ctime) of the file read -> (model description, variables)
_INTERFACES_LOCK = threading.Lock()


def read_interface(fmu_path, unzip_dir=None):
    """(model description, {name: ScalarVariable}) of an FMU file or extracted folder.

    Parsed once per process and file version: the result is kept under the path, size and
    modification time of the file read (``modelDescription.xml`` of a folder, or the archive), so a
    rebuilt FMU is read again. Callers must treat both as read-only (the master does). The variables
    of an FMI 3.0 FMU carry the FMI 2.0 type names (``standards.read_types_as_fmi2``)."""
    from fmpy import read_model_description

    src = Path(unzip_dir or fmu_path)
    probe = src / "modelDescription.xml" if src.is_dir() else src
    try:
        st = probe.stat()
        key = (str(probe.resolve()), st.st_size, st.st_mtime_ns, st.st_ino, st.st_ctime_ns)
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


@functools.lru_cache(maxsize=None)
def _fmu2_slave_class():
    """fmpy's ``FMU2Slave`` with its table of FMI functions derived once per process.

    fmpy derives the ctypes signature of every fmi2 function from its Python wrappers with
    ``inspect.signature`` at every load (~2 ms per instance, 40 % of loading five FMUs). The derived
    (argnames, argtypes, restype) are the same for every library; this subclass computes them with
    fmpy's own code the first time and only binds them to the library afterwards."""
    from fmpy.fmi2 import FMU2Slave

    class FMU2SlaveFast(FMU2Slave):   # the name must start with "FMU2": fmpy picks the prefix by it
        _table = None                 # ((name, argnames, argtypes, restype), ...)

        def _loadFunctions(self):
            cls = type(self)
            if cls._table is None:
                super()._loadFunctions()
                cls._table = tuple((name, f.argnames, f.argtypes, f.restype) for name, f in self._functions.items())
                return
            for name, argnames, argtypes, restype in cls._table:
                c_fun = getattr(self.dll, name)
                c_fun.argnames, c_fun.argtypes, c_fun.restype = argnames, argtypes, restype
                self._functions[name] = c_fun

    return FMU2SlaveFast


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


def _has_feedthrough(md) -> bool:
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


# --------------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------------

class _Caller:
    """Wraps FMI calls: converts status exceptions into FMUCallError with the FMU's log lines
    (its own, plus whatever any instance logged during the failing call)."""

    def __init__(self, inst: _Instance, run_log: list):
        self.inst = inst
        self.run_log = run_log

    def _lines(self, start: int) -> list:
        during = [f"({name}) {line}" if name != self.inst.component.name else line
                  for name, line in self.run_log[start:]]
        own = [line for line in self.inst.log if line not in during]
        return own[-10:] + during

    def __call__(self, function: str, t: float, fn, *args):
        from fmpy.fmi1 import FMICallException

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


def _make_callbacks(inst: _Instance, router: dict):
    """fmi2 callbacks whose logger files each message under the instance name the FMU passes.

    pythonfmu 0.7.0 keeps one logger for all instances that share its wrapper library (the last one
    instantiated), so messages are routed by the ``instanceName`` argument, not by the callback
    struct they arrived through. ``router`` maps instance name -> log list; every line also goes to
    ``router['*']`` (the run's log in arrival order)."""
    from fmpy.fmi1 import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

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


def _single_threaded_blas():
    """Limit BLAS thread pools to one thread for the run: FMU matrices are tiny, and OpenBLAS worker
    threads contending with the embedded interpreter made scipy's expm 50x slower (measured:
    a 400 s mission 5.9 s wall with the default pool, 2.1 s with one thread, logging on)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def fmu_paths_last(added=()) -> None:
    """Move FMU ``resources`` folders on sys.path (and the entries in ``added``) to its end, order
    kept, no duplicates.

    pythonfmu 0.7.0 inserts an FMU's ``resources`` folder at the *front* of sys.path at every
    fmi2Instantiate (again if it is already there) and never removes it. A plain pythonfmu FMU ships
    its own copy of the ``pythonfmu`` package and a top-level ``slave`` module there, so from then on
    an import of ``pythonfmu`` (or of any name the FMU ships) in this process -- and in every process
    it spawns, which inherits sys.path -- could load the FMU's copy instead of the installed package.
    At the end the entries still serve the FMU's own late imports of names nothing else provides,
    and shadow nothing. The master calls it after every fmi2Instantiate (``added``: what the call put
    on sys.path); the process pool and the watchdog before starting a child and in the child."""
    extra = set(added)
    moved = [p for p in sys.path if p in extra or (p and os.path.isfile(os.path.join(p, "slavemodule.txt")))]
    if not moved:
        return
    seen: set = set()
    kept = [p for p in sys.path if p not in moved and not (p in seen or seen.add(p))]
    sys.path[:] = kept + [p for p in moved if not (p in seen or seen.add(p))]


_COMPLETE = ".auvcosim-extracted"     # marker written last into a complete extraction (holds the digest)
CACHE_MAX_AGE_S = 7 * 24 * 3600         # an extraction no run has used for this long is removed


class _ExtractedFMUs:
    """FMU archives extracted once per machine and user, by content (SHA-256), into
    ``$TMPDIR/auvcosim-fmu-cache-<uid>/<stem>-<digest>/``, shared by every process.

    Extracting five FMUs and removing them again took ~0.25 s per run -- more than a whole 400 s
    mission in-process. With one folder per content, a run extracts nothing that any process has
    extracted before, and the FMUs' Python code is compiled once: Python keeps the bytecode next to
    it (compiling the five FMUs' embedded sources cost each new process ~0.1 s; :func:`_precompile`
    does it at extraction, so it also holds where bytecode writing is switched off). An archive is
    extracted into a private ``.partial`` folder that gets the marker file last and is then renamed
    into place (atomic: a concurrent process either sees a complete folder or none; the loser of a
    race removes its copy). Folders no run has used for :data:`CACHE_MAX_AGE_S` are removed by the
    next process that extracts something, as are unfinished ``.partial`` folders older than an hour
    and the per-process folders of the earlier layout whose process has ended. FMUs must not write
    into their extracted folder (FMI: the resources are read-only for the FMU); the bytecode cache
    is Python's own, written atomically.

    This used to break runs in spawned workers, until the cause was found: pythonfmu puts every
    instantiated FMU's ``resources`` folder at the front of sys.path, a long-lived folder keeps it
    importable there, spawned children inherit that sys.path, and a plain pythonfmu FMU's copy of
    ``pythonfmu`` then shadowed the installed one (a worker found every FMU stale and rebuilt them
    under the running co-simulations). :func:`fmu_paths_last` and the build's own check stop it."""

    def __init__(self):
        self._lock = threading.Lock()
        self._pid = None
        self._swept = False
        self._private = None
        self._dirs: dict = {}

    def root(self) -> Path:
        """The shared cache folder, if it is this user's own (not a link, owned by us, mode 0700);
        otherwise -- e.g. another user created that name in a shared /tmp -- a private folder for this
        process, removed at exit."""
        uid = os.getuid() if hasattr(os, "getuid") else 0
        parent = Path(tempfile.gettempdir()) / f"auvcosim-fmu-cache-{uid}"
        try:
            parent.mkdir(mode=0o700, exist_ok=True)
            st = os.lstat(parent)
            if stat.S_ISDIR(st.st_mode) and (not hasattr(os, "getuid") or st.st_uid == uid) and not st.st_mode & 0o077:
                return parent
        except OSError:
            pass
        if self._private is None or self._private[0] != os.getpid():
            private = Path(tempfile.mkdtemp(prefix="auvcosim-fmu-cache-private-"))
            atexit.register(shutil.rmtree, str(private), True)
            self._private = (os.getpid(), private)
        return self._private[1]

    def folder(self, fmu_path) -> Path:
        src = Path(fmu_path).resolve()
        digest = hashlib.sha256(src.read_bytes()).hexdigest()
        with self._lock:
            if self._pid != os.getpid():   # a forked child re-checks what it inherited
                self._pid, self._dirs, self._swept = os.getpid(), {}, False
            folder = self._dirs.get(digest)
            if folder is not None and _touch(folder / _COMPLETE):
                return folder                    # (the touch records the use for the sweep)
            parent = self.root()
            if not self._swept:
                self._swept = True
                _sweep_cache(parent)
            folder = parent / f"{src.stem}-{digest[:24]}"
            marker = folder / _COMPLETE
            if not _is_complete(marker, digest):
                self._extract(src, digest, parent, folder)
            _touch(marker)                       # last use, for the sweep
            self._dirs[digest] = folder
            return folder

    @staticmethod
    def _extract(src: Path, digest: str, parent: Path, folder: Path) -> None:
        partial = Path(tempfile.mkdtemp(prefix=f".{folder.name}.partial-", dir=parent))
        try:
            safe_extract(src, partial)
            _precompile(partial)
            (partial / _COMPLETE).write_text(digest)
            for _ in range(3):
                try:
                    os.rename(partial, folder)
                    return
                except OSError:
                    if _is_complete(folder / _COMPLETE, digest):
                        return                  # another process finished the same extraction first
                # a damaged folder (no or wrong marker): move it aside under a unique name first, so
                # a concurrent repair that just installed a complete copy is never deleted
                aside = Path(tempfile.mkdtemp(prefix=f".{folder.name}.damaged-", dir=parent))
                try:
                    os.rename(folder, aside / "x")
                except OSError:
                    pass
                shutil.rmtree(aside, ignore_errors=True)
            raise OSError(f"could not install the extraction of {src} at {folder}")
        finally:
            shutil.rmtree(partial, ignore_errors=True)


def _precompile(folder: Path) -> None:
    """Compile the Python sources of an extracted FMU into its ``__pycache__`` folders, once.

    Every process that loads a pythonfmu FMU imports its sources; compiling the five FMUs' embedded
    packages cost each new process ~0.1 s (a sweep worker, every CLI run). Python writes that
    bytecode itself unless PYTHONDONTWRITEBYTECODE / -B is set (as on this project's machines and in
    every spawned worker of such a process); it reads it in either case. The cache folder is this
    module's own, not a source tree, so it is compiled here regardless. Errors are left to the
    import, which reports them where they matter."""
    import compileall

    resources = folder / "resources"
    if resources.is_dir():
        try:
            compileall.compile_dir(str(resources), quiet=2, workers=1)
        except Exception:  # noqa: BLE001 -- an optimisation only
            pass


def _touch(marker: Path) -> bool:
    """Set the marker's time to now; False if it is gone."""
    try:
        os.utime(marker)
        return True
    except OSError:
        return False


def _is_complete(marker: Path, digest: str) -> bool:
    try:
        return marker.read_text() == digest
    except OSError:
        return False


def _sweep_cache(parent: Path) -> None:
    """Remove extractions unused for CACHE_MAX_AGE_S, ``.partial`` folders older than an hour and the
    per-process folders (``<pid>-*``, the earlier layout) of processes that no longer run."""
    now = time.time()
    for child in parent.iterdir():
        name = child.name
        try:
            marker = child / _COMPLETE
            if marker.exists():                           # an extraction (whatever its name)
                if now - marker.stat().st_mtime > CACHE_MAX_AGE_S:
                    shutil.rmtree(child, ignore_errors=True)
            elif name.startswith(".") and (".partial-" in name or ".damaged-" in name):
                if now - child.stat().st_mtime > 3600:
                    shutil.rmtree(child, ignore_errors=True)
            elif name.split("-", 1)[0].isdigit():         # the earlier per-process layout
                try:
                    os.kill(int(name.split("-", 1)[0]), 0)
                except ProcessLookupError:
                    shutil.rmtree(child, ignore_errors=True)
        except (OSError, ValueError):
            continue


_EXTRACTED = _ExtractedFMUs()
_REUSE = [True]


@contextlib.contextmanager
def reuse_extractions(on: bool = True):
    """Whether :class:`CoSimulation` without ``workdir`` uses the extraction shared by content (see
    :class:`_ExtractedFMUs`; the default) or, with ``on=False``, extracts into a fresh temporary
    folder per run that is removed afterwards (nothing of the run stays on disk)."""
    old = _REUSE[0]
    _REUSE[0] = bool(on)
    try:
        yield
    finally:
        _REUSE[0] = old


class CoSimulation:
    """Load a :class:`System`, run an :class:`Experiment`, return a :class:`CosimResult`.

    ``CoSimulation(system).run(experiment)``. Each FMU is extracted once per content into a cache
    folder shared by all processes (see :class:`_ExtractedFMUs`); into ``workdir`` for this run when
    given (kept); or, inside ``reuse_extractions(False)``, into a temporary folder per run removed
    afterwards.
    """

    def __init__(self, system: System, workdir: str | None = None):
        self.system = system
        self.workdir = workdir

    # -- loading ---------------------------------------------------------------------------------
    def _load(self, root: Path) -> dict:
        problems = check_system(self.system)
        if problems:
            raise ConfigurationError(problems, "system")
        insts, interfaces = {}, {}
        cache = {}
        for c in self.system.components:
            src = str(Path(c.fmu).resolve())
            if src not in cache:
                cache[src] = (_EXTRACTED.folder(src) if root is None
                              else safe_extract(src, root / f"{len(cache):02d}_{Path(src).stem}"))
            unzip = cache[src]
            md, variables = read_interface(c.fmu, unzip)
            if md.coSimulation is None:
                problems.append(f"component {c.name!r}: {c.fmu!r} does not support co-simulation")
                continue
            insts[c.name] = _Instance(c, md, str(unzip), variables, fmi=standards.fmi_version(md))
            interfaces[c.name] = variables
        problems += standards.unsupported_types(self.system, interfaces)
        problems += check_system(self.system, interfaces)
        if problems:
            raise ConfigurationError(problems, "system")
        return insts

    def run(self, exp: Experiment, progress=None) -> CosimResult:
        """Run ``exp``; ``progress(k, n)`` is called after every step when given."""
        tmp, root = None, None
        if self.workdir is not None:
            root = Path(self.workdir)
            root.mkdir(parents=True, exist_ok=True)
        elif not _REUSE[0]:
            tmp = tempfile.mkdtemp(prefix="auvcosim-")
            root = Path(tmp)
        try:
            insts = self._load(root)
            with _single_threaded_blas():
                return self._run(insts, exp, progress)
        finally:
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)

    def _run(self, insts: dict, exp: Experiment, progress) -> CosimResult:
        slave_classes = {2: _fmu2_slave_class(), 3: standards.slave_class()}
        wall0 = time.perf_counter()
        h, t0, n = float(exp.step_size), float(exp.start_time), exp.n_steps
        feed = {name: _has_feedthrough(i.md) for name, i in insts.items()}
        order = causal_order(self.system, feed)

        # recorded variables
        if exp.record is None:
            record = [(name, v.name) for name, i in insts.items() for v in i.md.modelVariables
                      if v.causality == "output"]
        else:
            record = list(exp.record)
            bad = [f"{a}.{b}" for a, b in record if a not in insts or b not in insts[a].variables]
            if bad:
                raise ConfigurationError([f"cannot record {x}: no such instance variable" for x in bad], "experiment")
        problems = []
        for a, b in exp.bounds:
            if a not in insts or b not in insts[a].variables:
                problems.append(f"bound on {a}.{b}: no such instance variable")
            elif (a, b) not in record:
                problems.append(f"bound on {a}.{b}: the variable is not recorded (bounds are checked on "
                                f"recorded values; add it to record)")
        if problems:
            raise ConfigurationError(problems, "experiment")
        names = [f"{a}.{b}" for a, b in record]
        values = np.full((n + 1, len(record)), np.nan)
        times = t0 + h * np.arange(n + 1)
        result = CosimResult(names, times[:0], values[:0], logs={k: i.log for k, i in insts.items()})

        # value-reference plans: per instance, per type -> (vrs, columns)
        rec_plan = defaultdict(lambda: defaultdict(lambda: ([], [])))
        for col, (a, b) in enumerate(record):
            v = insts[a].variables[b]
            vrs, cols = rec_plan[a][v.type]
            vrs.append(v.valueReference)
            cols.append(col)
        # connection plans: per destination instance -> list of (src, type, src_vrs, dst_vrs)
        in_plan = defaultdict(list)
        grouped = defaultdict(lambda: ([], []))
        for conn in self.system.connections:
            sv = insts[conn.start[0]].variables[conn.start[1]]
            dv = insts[conn.end[0]].variables[conn.end[1]]
            s_vrs, d_vrs = grouped[(conn.end[0], conn.start[0], sv.type)]
            s_vrs.append(sv.valueReference)
            d_vrs.append(dv.valueReference)
        for (dst, src, typ), (s_vrs, d_vrs) in grouped.items():
            in_plan[dst].append((src, typ, s_vrs, d_vrs))
        out_plan = defaultdict(lambda: defaultdict(list))  # src -> type -> vrs needed downstream
        for (dst, src, typ), (s_vrs, _) in grouped.items():
            for vr in s_vrs:
                if vr not in out_plan[src][typ]:
                    out_plan[src][typ].append(vr)
        latest = {}  # (src, type, vr) -> value

        router = {name: i.log for name, i in insts.items()}
        router["*"] = []
        callers = {name: _Caller(i, router["*"]) for name, i in insts.items()}
        t = t0
        phase = "instantiate"
        k_done = -1

        def get(name, typ, vrs, t):
            inst = insts[name]
            fn = getattr(inst.slave, standards.method_name(inst.fmi, "Get", typ))
            return callers[name](standards.function_name(inst.fmi, "Get", typ), t, fn, vrs)

        def set_(name, typ, vrs, vals, t):
            inst = insts[name]
            fn = getattr(inst.slave, standards.method_name(inst.fmi, "Set", typ))
            callers[name](standards.function_name(inst.fmi, "Set", typ), t, fn, vrs, vals)

        vr_names = {name: {(v.type, v.valueReference): v.name for v in i.md.modelVariables}
                    for name, i in insts.items()}

        def refresh_outputs(name, t):
            for typ, vrs in out_plan[name].items():
                for vr, val in zip(vrs, get(name, typ, vrs, t)):
                    if exp.check_finite and typ == REAL and not math.isfinite(val):
                        # blame the producer before a consumer rejects the value
                        raise DivergenceError(name, vr_names[name][(typ, vr)], float(val), t, log=insts[name].log)
                    latest[(name, typ, vr)] = val

        def apply_inputs(name, t):
            for src, typ, s_vrs, d_vrs in in_plan[name]:
                vals = [latest.get((src, typ, vr)) for vr in s_vrs]
                if any(v is None for v in vals):
                    continue  # upstream not initialised yet (only during initialisation)
                set_(name, typ, d_vrs, vals, t)

        def record_row(k, t):
            for name, by_type in rec_plan.items():
                for typ, (vrs, cols) in by_type.items():
                    vals = get(name, typ, vrs, t)
                    if typ == STRING:
                        vals = [np.nan] * len(vals)
                    values[k, cols] = vals
            if exp.check_finite or exp.bounds:
                _check_row(insts, record, exp, values[k], t)

        rt = RealtimeStats(exp.realtime_factor) if exp.realtime_factor else None
        step_times = []
        try:
            for name in order:
                inst = insts[name]
                md = inst.md
                inst.slave = slave_classes[inst.fmi](guid=md.guid, unzipDirectory=inst.unzip_dir,
                                                     modelIdentifier=md.coSimulation.modelIdentifier,
                                                     instanceName=name)
                path_before = set(sys.path)
                try:
                    if inst.fmi == 2:
                        inst.callbacks = _make_callbacks(inst, router)
                        callers[name]("fmi2Instantiate", t, inst.slave.instantiate, False, inst.callbacks,
                                      exp.logging_on)
                    else:
                        inst.callbacks = standards.make_fmi3_logger(inst.log, name, router["*"])
                        callers[name]("fmi3InstantiateCoSimulation", t, standards.instantiate, inst.slave,
                                      inst.callbacks, exp.logging_on)
                finally:
                    fmu_paths_last([p for p in sys.path if p not in path_before])
                inst.instantiated = True
            phase = "initialise"
            for name in order:
                inst = insts[name]
                if inst.fmi == 2:
                    callers[name]("fmi2SetupExperiment", t, inst.slave.setupExperiment, None, t0, exp.stop_time)
                by_type = defaultdict(lambda: ([], []))
                for pname, pval in inst.component.parameters.items():
                    v = inst.variables[pname]
                    vrs, vals = by_type[v.type]
                    vrs.append(v.valueReference)
                    vals.append(_coerce(pval, v.type))
                for typ, (vrs, vals) in by_type.items():
                    set_(name, typ, vrs, vals, t)
                if inst.fmi == 2:
                    callers[name]("fmi2EnterInitializationMode", t, inst.slave.enterInitializationMode)
                else:
                    callers[name]("fmi3EnterInitializationMode", t, standards.enter_initialization_mode,
                                  inst.slave, t0, exp.stop_time)
            for name in order:
                apply_inputs(name, t)
                callers[name](f"fmi{insts[name].fmi}ExitInitializationMode", t,
                              insts[name].slave.exitInitializationMode)
                refresh_outputs(name, t)
            for name in order:   # final propagation: inputs from FMUs later in the order
                apply_inputs(name, t)
            try:
                record_row(0, t)
            except DivergenceError:
                k_done = 0
                raise
            k_done = 0
            phase = "step"
            loop = _StepLoop(insts, order, record, self.system.connections, latest, exp, values, times)
            try:
                k_done = loop.run(n, t0, h, exp.algorithm is Algorithm.GAUSS_SEIDEL, rt, step_times, progress,
                                  callers, router["*"])
            finally:
                k_done = max(k_done, loop.k_done)
                t = loop.t
                if exp.profile:
                    result.step_profile = loop.profile_report()
            result.status = "ok"
        except FMUCallError as exc:
            result.status = "discarded" if exc.status == 2 else "error"
            result.error = exc
        except DivergenceError as exc:
            result.status = "diverged"
            result.error = exc

        except SimulationError as exc:
            result.status = "error"
            result.error = exc
        finally:
            # FMI 2.0: after fmi2Fatal no function of that FMU may be called for any of its instances
            # (pythonfmu 0.7.0 has already released the instance: freeing it again crashes the host).
            dead = {i.unzip_dir for i in insts.values() if i.fatal}
            result.abandoned = sorted(n for n, i in insts.items() if i.instantiated and i.unzip_dir in dead)
            for name in reversed(order):
                inst = insts[name]
                if not inst.instantiated or inst.unzip_dir in dead:
                    continue
                try:
                    if not inst.failed and phase != "instantiate":
                        inst.slave.terminate()
                except Exception:
                    pass
                try:
                    inst.slave.freeInstance()
                except Exception:
                    pass
                inst.instantiated = False
        rows = k_done + 1
        result.time = times[:rows].copy()
        result.values = values[:rows].copy()
        result.wall_time = time.perf_counter() - wall0
        if rt is not None and len(step_times) > 1:
            dts = np.diff(step_times)
            rt.step_time_mean, rt.step_time_std, rt.step_time_max = float(dts.mean()), float(dts.std()), float(dts.max())
        result.realtime = rt
        result.order = order
        return result


def _check_row(insts: dict, record: list, exp: Experiment, row, t: float) -> None:
    """Raise DivergenceError for the first column of a recorded row that is not finite (Real
    variables, with ``exp.check_finite``) or outside its bound in ``exp.bounds`` (NaN included)."""
    for col, (a, b) in enumerate(record):
        val = row[col]
        if exp.check_finite and not math.isfinite(val) and insts[a].variables[b].type == REAL:
            raise DivergenceError(a, b, float(val), t, log=insts[a].log)
        bound = exp.bounds.get((a, b))
        if bound is not None and not abs(val) <= bound:
            raise DivergenceError(a, b, float(val), t, bound, log=insts[a].log)


class _StepLoop:
    """The communication-step loop with every call planned in advance.

    All value references, ctypes arrays and buffers are built once: outputs are read with one
    ``fmi2Get<Type>`` per instance and type straight into a numpy buffer (the values consumers need
    and the recorded ones of that instance together: after its doStep nothing changes them before
    the row is recorded), inputs are gathered from it with one ``np.take`` and set with one
    ``fmi2Set<Type>`` per instance and type. The raw fmi2 functions are called (statuses checked here
    as fmpy does: > warning raises). Strings, rare on connections and recorded as NaN, go through
    fmpy's wrappers. With ``Experiment.profile`` the same loop runs with timing wrappers around
    each FMI function; without it nothing is timed.
    """

    _CTYPE = {REAL: ctypes.c_double, INTEGER: ctypes.c_int, BOOLEAN: ctypes.c_int}
    _DTYPE = {REAL: np.float64, INTEGER: np.int32, BOOLEAN: np.int32}

    def __init__(self, insts, order, record, connections, latest, exp, values, times):
        self.insts, self.order, self.record, self.exp = insts, order, record, exp
        self.values, self.times = values, times
        self.k_done, self.t = 0, float(times[0])
        self.timing = {} if exp.profile else None
        # which (instance, type, vr) each instance must read after its doStep: first what consumers
        # need (checked finite right away), then what is recorded
        fetch = {name: {typ: [] for typ in self._CTYPE} for name in order}
        needed = {name: {typ: 0 for typ in self._CTYPE} for name in order}
        self.string_links, self.string_latest = [], {}
        for conn in connections:
            sv = insts[conn.start[0]].variables[conn.start[1]]
            if sv.type == STRING:
                self.string_links.append(conn)
                self.string_latest[conn.start] = latest.get((conn.start[0], STRING, sv.valueReference), "")
                continue
            lst = fetch[conn.start[0]][sv.type]
            if sv.valueReference not in lst:
                lst.append(sv.valueReference)
        for name in order:
            for typ in self._CTYPE:
                needed[name][typ] = len(fetch[name][typ])
        for a, b in record:
            v = insts[a].variables[b]
            if v.type != STRING and v.valueReference not in fetch[a][v.type]:
                fetch[a][v.type].append(v.valueReference)
        slot, size = {}, {typ: 0 for typ in self._CTYPE}
        for name in order:
            for typ, vrs in fetch[name].items():
                for vr in vrs:
                    slot[(name, typ, vr)] = size[typ]
                    size[typ] += 1
        self.buf = {typ: np.zeros(max(size[typ], 1), dtype=self._DTYPE[typ]) for typ in self._CTYPE}
        for key, i in slot.items():   # the outputs read during initialisation
            if key in latest:
                self.buf[key[1]][i] = latest[key]
        self.vr_names = {name: {(v.type, v.valueReference): v.name for v in insts[name].md.modelVariables}
                         for name in order}
        # per instance: gets [(fn, vr array, n, ptr, label, first slot, n needed)], sets [(fn, vr array,
        # n, ptr, stage, source slots, label)]
        self.gets, self.sets, self.finite = {}, {}, {}
        for name in order:
            slave = insts[name].slave
            gets = []
            for typ, vrs in fetch[name].items():
                if not vrs:
                    continue
                off = slot[(name, typ, vrs[0])]
                ptr = (self._CTYPE[typ] * len(vrs)).from_address(self.buf[typ].ctypes.data
                                                                 + off * self.buf[typ].itemsize)
                fmi = insts[name].fmi
                label = standards.function_name(fmi, "Get", typ)
                fn = standards.raw_call(fmi, "Get", typ, self._fn(slave, label, name), len(vrs))
                gets.append((fn, (ctypes.c_uint * len(vrs))(*vrs), len(vrs), ptr,
                             label, typ, off, needed[name][typ]))
            self.gets[name] = gets
            self.finite[name] = [(self.buf[REAL][off:off + nn], off, off + nn) for fn, _, _, _, _, typ, off, nn
                                 in gets if typ == REAL and nn and exp.check_finite]
            grouped = {typ: ([], []) for typ in self._CTYPE}
            for conn in connections:
                if conn.end[0] != name or conn in self.string_links:
                    continue
                sv = insts[conn.start[0]].variables[conn.start[1]]
                dv = insts[name].variables[conn.end[1]]
                src_slots, dst_vrs = grouped[sv.type]
                src_slots.append(slot[(conn.start[0], sv.type, sv.valueReference)])
                dst_vrs.append(dv.valueReference)
            sets = []
            for typ, (src_slots, dst_vrs) in grouped.items():
                if not dst_vrs:
                    continue
                stage = np.zeros(len(dst_vrs), dtype=self._DTYPE[typ])
                ptr = (self._CTYPE[typ] * len(dst_vrs)).from_address(stage.ctypes.data)
                fmi = insts[name].fmi
                label = standards.function_name(fmi, "Set", typ)
                fn = standards.raw_call(fmi, "Set", typ, self._fn(slave, label, name), len(dst_vrs))
                sets.append((fn, (ctypes.c_uint * len(dst_vrs))(*dst_vrs), len(dst_vrs),
                             ptr, stage, np.array(src_slots, dtype=np.intp), self.buf[typ], label))
            self.sets[name] = sets
        # recording: per type, buffer slots -> columns
        self.rec = []
        for typ in self._CTYPE:
            cols = [c for c, (a, b) in enumerate(record) if insts[a].variables[b].type == typ]
            if cols:
                src = [slot[(record[c][0], typ, insts[record[c][0]].variables[record[c][1]].valueReference)]
                       for c in cols]
                self.rec.append((self.buf[typ], np.array(src, dtype=np.intp), np.array(cols, dtype=np.intp)))
        self.rec_direct = (len(self.rec) == 1 and len(self.rec[0][2]) == len(record)
                           and np.array_equal(self.rec[0][2], np.arange(len(record))))
        self.string_cols = [c for c, (a, b) in enumerate(record) if insts[a].variables[b].type == STRING]
        self.real_cols = np.array([c for c, (a, b) in enumerate(record) if insts[a].variables[b].type == REAL],
                                  dtype=np.intp)
        self.all_real = len(self.real_cols) == len(record)
        self.bounds = [(c, float(exp.bounds[rv])) for c, rv in enumerate(record) if rv in exp.bounds]  # few: Python
        self.do_steps = {name: standards.raw_do_step(insts[name].fmi, self._fn(insts[name].slave,
                                                                                 f"fmi{insts[name].fmi}DoStep", name))
                         for name in order}

    def _fn(self, slave, function, name):
        fn = slave._functions[function]
        if self.timing is None:
            return fn
        acc = self.timing.setdefault((name, function), [0.0, 0])
        pc = time.perf_counter

        def timed(*args):
            t = pc()
            try:
                return fn(*args)
            finally:
                acc[0] += pc() - t
                acc[1] += 1
        return timed

    def run(self, n, t0, h, gs, rt, step_times, progress, callers, run_log) -> int:
        insts, order, values, exp = self.insts, self.order, self.values, self.exp
        gets, sets, finite, do_steps = self.gets, self.sets, self.finite, self.do_steps
        comps = {name: insts[name].slave.component for name in order}
        blocks = [(name, comps[name], sets[name], do_steps[name], gets[name], finite[name]) for name in order]
        rec, rec_direct = self.rec, self.rec_direct
        check_rows = exp.check_finite or bool(exp.bounds)
        check_finite, all_real, real_cols = exp.check_finite, self.all_real, self.real_cols
        bounds = self.bounds
        strings = bool(self.string_links or self.string_cols)
        take, perf = np.take, time.perf_counter
        cur, function, mark = None, "", 0
        wall_start = perf()
        self.wall_start = wall_start

        # The three parts of one FMU's communication step; Gauss-Seidel runs them FMU by FMU, Jacobi
        # each part for all FMUs. ``function`` names the call under way for the error handler below.
        def push(name, comp, sts, t):
            nonlocal function
            if strings:
                self._strings_in(name, t, callers)
            for fn, vrs, nv, ptr, stage, src, buf, function in sts:
                buf.take(src, out=stage)
                status = fn(comp, vrs, nv, ptr)
                if status > 1:
                    raise self._error(name, function, status, t, callers, mark)

        def advance(name, comp, step, t):
            nonlocal function
            function = "fmi2DoStep"       # (the FMI 3.0 name is put in by _error / _step_label)
            status = step(comp, t, h, 1)
            if status:
                if status > 1:
                    raise self._error(name, function, status, t, callers, mark)
                insts[name].log.append(f"[master] doStep returned warning at t = {t:g} s")

        def pull(name, comp, gts, fin, t):
            nonlocal function
            for fn, vrs, nv, ptr, function, typ, a, nn in gts:
                status = fn(comp, vrs, nv, ptr)
                if status > 1:
                    raise self._error(name, function, status, t, callers, mark)
            for view, a, b in fin:
                total = sum(view.tolist())
                if total - total != 0.0:   # a NaN or inf (or a finite overflow: _blame decides)
                    self._blame(name, a, b, t)
            if strings:
                self._strings_out(name, t, callers)

        try:
            for k in range(n):
                t = t0 + k * h
                self.t = t
                if gs:
                    for name, comp, sts, step, gts, fin in blocks:
                        cur, mark = name, len(run_log)
                        push(name, comp, sts, t)
                        advance(name, comp, step, t)
                        pull(name, comp, gts, fin, t + h)
                else:
                    for name, comp, sts, step, gts, fin in blocks:
                        cur, mark = name, len(run_log)
                        push(name, comp, sts, t)
                    for name, comp, sts, step, gts, fin in blocks:
                        cur, mark = name, len(run_log)
                        advance(name, comp, step, t)
                    for name, comp, sts, step, gts, fin in blocks:
                        cur, mark = name, len(run_log)
                        pull(name, comp, gts, fin, t + h)
                cur = None
                t = t0 + (k + 1) * h
                self.t = t
                row = values[k + 1]
                if rec_direct:
                    take(rec[0][0], rec[0][1], out=row)
                else:
                    for buf, src, cols in rec:
                        row[cols] = buf[src]
                if check_rows:
                    bad = False
                    if check_finite:   # screen by one sum; _check_row does the exact per-value check
                        total = sum((row if all_real else row[real_cols]).tolist())
                        bad = total - total != 0.0
                    if not bad and bounds:
                        for c, bound in bounds:
                            if not abs(row[c]) <= bound:      # NaN too, when check_finite is off
                                bad = True
                                break
                    if bad:
                        self.k_done = k + 1   # the row is complete: keep the values that broke the bound
                        _check_row(insts, self.record, exp, row, t)
                self.k_done = k + 1
                if rt is not None:
                    target = wall_start + (k + 1) * h / rt.factor
                    now = perf()
                    step_times.append(now)
                    if now > target:
                        rt.deadline_misses += 1
                        rt.max_lateness = max(rt.max_lateness, now - target)
                    else:
                        time.sleep(target - now)
                if progress is not None:
                    progress(k + 1, n)
        except SimulationError:
            raise
        except Exception as exc:
            if cur is None:
                raise
            inst = insts[cur]
            inst.failed = True   # ctypes errors and the like, as _Caller reports them
            raise FMUCallError(cur, self._step_label(cur, function), 3, self.t, callers[cur]._lines(mark),
                               detail=f"{type(exc).__name__}: {exc}") from None
        finally:
            self.loop_time = perf() - wall_start
        return self.k_done

    def _step_label(self, name, function):
        return f"fmi{self.insts[name].fmi}DoStep" if function == "fmi2DoStep" else function

    def _error(self, name, function, status, t, callers, mark):
        function = self._step_label(name, function)
        inst = self.insts[name]
        inst.failed = status >= 3
        inst.fatal = status >= 4
        return FMUCallError(name, function, status, t, callers[name]._lines(mark))

    def _blame(self, name, a, b, t):
        """Raise for the first non-finite value read from ``name`` in buffer slots [a, b)."""
        for fn, vrs, nv, ptr, function, typ, off, nn in self.gets[name]:
            if typ == REAL and off == a:
                for j in range(b - a):
                    val = float(self.buf[REAL][a + j])
                    if not math.isfinite(val):
                        raise DivergenceError(name, self.vr_names[name][(REAL, vrs[j])], val, t,
                                              log=self.insts[name].log)

    # -- strings: fmpy's wrappers (seldom connected; recorded as NaN) -------------------------------
    def _strings_in(self, name, t, callers):
        conns = [c for c in self.string_links if c.end[0] == name]
        if not conns:
            return
        vals = [self.string_latest[c.start] for c in conns]
        vrs = [self.insts[name].variables[c.end[1]].valueReference for c in conns]
        callers[name](standards.function_name(self.insts[name].fmi, "Set", STRING), t,
                      self.insts[name].slave.setString, vrs, vals)

    def _strings_out(self, name, t, callers):
        conns = [c for c in self.string_links if c.start[0] == name]
        if not conns:
            return
        vrs = [self.insts[name].variables[c.start[1]].valueReference for c in conns]
        vals = callers[name](standards.function_name(self.insts[name].fmi, "Get", STRING), t,
                             self.insts[name].slave.getString, vrs)
        for c, v in zip(conns, vals):
            self.string_latest[c.start] = v

    def profile_report(self) -> dict:
        """Mean wall time per communication step [s]: per FMU in doStep / get / set, and the master's
        own share (the loop's time minus every FMI call; it includes the timers' own overhead)."""
        steps = max(self.k_done, 1)
        fmus = {}
        fmi_total = 0.0
        for (name, function), (secs, calls) in self.timing.items():
            kind = "doStep" if function.endswith("DoStep") else ("get" if "Get" in function else "set")
            d = fmus.setdefault(name, {"doStep": 0.0, "get": 0.0, "set": 0.0, "calls": 0})
            d[kind] += secs / steps
            d["calls"] += calls
            fmi_total += secs
        loop = getattr(self, "loop_time", 0.0)
        return {"steps": self.k_done, "step_s": loop / steps,
                "doStep_s": sum(d["doStep"] for d in fmus.values()),
                "get_set_s": sum(d["get"] + d["set"] for d in fmus.values()),
                "master_s": max(loop - fmi_total, 0.0) / steps, "fmus": fmus}


def _coerce(value, typ):
    if typ == REAL:
        return float(value)
    if typ == INTEGER:
        if isinstance(value, bool) or int(value) != value:
            raise ConfigurationError(f"value {value!r} is not an integer")
        return int(value)
    if typ == BOOLEAN:
        return bool(value)
    return str(value)
