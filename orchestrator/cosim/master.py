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

Link effects: a connection may carry a :class:`LinkEffect` (transport delay, jitter, drops, in
communication steps, seeded): in either algorithm its consumer then gets the samples the link delivers
(:mod:`.links`); the generated loop gains one line per set call with such a link, and none without.

Initialisation: all instances enter initialisation mode; then, in causal order, each gets its
connected inputs from upstream outputs and exits initialisation mode, so its outputs at t0 are
valid for the next one. A final propagation sets every input before the first step.
``Experiment(initial_inputs=InitialInputs.ZERO)`` instead propagates nothing during initialisation
and starts every connected input at 0 (fmpy's ``simulate_ssp`` does that).

Statuses: warning -> logged; discard -> the run stops cleanly (``status = 'discarded'``); error or
fatal, or an exception -> the run stops and :class:`FMUCallError` names the FMU, time, call and the
FMU's own log lines. A stop request (SIGINT/SIGTERM inside :func:`.interrupt.stop_on_signals`) is read
before instantiation and between steps: ``status = 'interrupted'``, ``stopped_by`` names the signal.
Recorded results are kept in every case, and every instance is terminated and freed (``finally``).

Before anything is instantiated, each FMU is checked (:mod:`.fmu_checks`: a readable modelDescription
of FMI 2.0 with co-simulation, a binary for this platform, Python sources that compile, parameter
values of the right type) and the recorder's rows must fit in memory; every problem is a
:class:`ConfigurationError`, never a crash of the host.
"""
from __future__ import annotations

import math
import os
import shutil
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Callable

import numpy as np

from . import standards
from .archive import safe_extract
from .errors import ConfigurationError, DivergenceError, FMUCallError, Interrupted, SimulationError
from .extraction import CACHE_MAX_AGE_S, EXTRACTED, reuse_extractions, reusing_extractions
from .fmi import Caller, Instance, keep_loaded, make_callbacks, restore_fmpy_logger, slave_class
from .fmu_checks import checked_value, read_checked_interface
from .fmu_paths import resource_uri, safe_name, safe_temp_root
from .hygiene import fmu_paths_last, single_threaded_blas
from .interface import causal_order, check_system, has_feedthrough, read_interface
from .interrupt import STOP
from .steploop import StepLoop, all_finite, check_row
from .system import (
    BOOLEAN,
    INTEGER,
    REAL,
    STRING,
    Algorithm,
    Component,
    Connection,
    CosimResult,
    Experiment,
    InitialInputs,
    LinkEffect,
    RealtimeStats,
    RunStatus,
    System,
    recorded_variables,
)

# The core's public API in one import (each name lives in the module named above).
__all__ = ["Algorithm", "Component", "Connection", "CoSimulation", "CosimResult", "Experiment", "RealtimeStats",
           "RunStatus", "System", "CACHE_MAX_AGE_S", "causal_order", "check_system", "fmu_paths_last",
           "read_interface", "reuse_extractions", "InitialInputs", "LinkEffect"]


class CoSimulation:
    """Load a :class:`System`, run an :class:`Experiment`, return a :class:`CosimResult`.

    ``CoSimulation(system).run(experiment)``. Each FMU is extracted once per content into a cache
    folder shared by all processes (see :mod:`.extraction`); into ``workdir`` for this run when
    given (kept); or, inside ``reuse_extractions(False)``, into a temporary folder per run removed
    afterwards. ``on_slave(slave)`` sees every fmpy slave before its first FMI call (the watchdog uses it
    with :func:`.fmi.wrap_functions`).
    """

    def __init__(self, system: System, workdir: str | None = None, on_slave: Callable | None = None):
        self.system = system
        self.workdir = workdir
        self.on_slave = on_slave   # called with every fmpy slave right after it is made (the watchdog's hook)

    # -- loading ---------------------------------------------------------------------------------
    def _load(self, root: Path) -> dict:
        problems = check_system(self.system)
        if problems:
            raise ConfigurationError(problems, "system")
        insts, interfaces = {}, {}
        cache = {}
        for c in self.system.components:
            src = _file_identity(c.fmu)
            if src not in cache:
                cache[src] = (EXTRACTED.folder(c.fmu) if root is None
                              else safe_extract(c.fmu, root / f"{len(cache):02d}_{safe_name(Path(c.fmu).resolve().stem)}"))
            unzip = cache[src]
            interface, found = read_checked_interface(c.name, c.fmu, unzip)
            if interface is None:
                problems += found
                continue
            md, variables = interface
            try:
                resource_uri(unzip)      # a folder pythonfmu could not be told about is refused here
            except ConfigurationError as exc:
                problems += [f"component {c.name!r}: {p}" for p in exc.problems]
                continue
            insts[c.name] = Instance(c, md, str(unzip), variables, kept=root is None, fmi=standards.fmi_version(md))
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
        elif not reusing_extractions():
            tmp = tempfile.mkdtemp(prefix="auvcosim-", dir=safe_temp_root())
            root = Path(tmp)
        try:
            t_load = time.perf_counter()
            insts = self._load(root)
            load_s = time.perf_counter() - t_load
            with single_threaded_blas():
                return self._run(insts, exp, progress, load_s)
        finally:
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)

    def _run(self, insts: dict, exp: Experiment, progress, load_s: float = 0.0) -> CosimResult:
        wall0 = time.perf_counter()
        h, t0, n = float(exp.step_size), float(exp.start_time), exp.n_steps
        order = causal_order(self.system, {name: has_feedthrough(i.md) for name, i in insts.items()})
        record = _checked_record(insts, exp)
        _check_memory(n + 1, len(record))
        values = np.full((n + 1, len(record)), np.nan)
        times = t0 + h * np.arange(n + 1)
        result = CosimResult([f"{a}.{b}" for a, b in record], times[:0], values[:0],
                             logs={k: i.log for k, i in insts.items()})
        run = _Run(insts, self.system, exp, record, values)
        rt = RealtimeStats(exp.realtime_factor) if exp.realtime_factor else None
        step_times: list = []
        k_done, phase = -1, "instantiate"
        marks = [time.perf_counter()]   # phase boundaries: instantiate, initialise (+ row 0), step, release
        try:
            _stop_point(t0, 0)
            run.instantiate(order, self.on_slave)
            phase = "initialise"
            marks.append(time.perf_counter())
            run.initialise(order)
            k_done = 0                   # row 0 is recorded (and kept if it diverged)
            run.record_row(0, t0)
            phase = "step"
            marks.append(time.perf_counter())
            loop = StepLoop(insts, order, record, self.system.connections, run.latest, exp, values, times)
            try:
                k_done = loop.run(n, t0, h, exp.algorithm is Algorithm.GAUSS_SEIDEL, rt, step_times, progress,
                                  run.callers, run.router["*"])
            finally:
                k_done = max(k_done, loop.k_done)
                result.links = loop.link_report()
                if exp.profile:
                    result.step_profile = loop.profile_report()
            result.status = RunStatus.OK
        except Interrupted as exc:
            result.status = RunStatus.INTERRUPTED
            result.error = exc
            result.stopped_by = exc.signal
        except FMUCallError as exc:
            result.status = RunStatus.DISCARDED if exc.status == 2 else RunStatus.ERROR
            result.error = exc
        except DivergenceError as exc:
            result.status = RunStatus.DIVERGED
            result.error = exc
        except SimulationError as exc:
            result.status = RunStatus.ERROR
            result.error = exc
        finally:
            marks.append(time.perf_counter())
            result.abandoned = _release(insts, order, terminate=phase != "instantiate")
            marks.append(time.perf_counter())
            if result.step_profile is not None and len(marks) == 5:
                result.step_profile["phases"] = _phases(load_s, marks, len(insts))
        rows = k_done + 1
        # a complete run hands over its buffers (no second copy of what was recorded); a partial one a
        # copy of the rows reached, so the unused rest is freed
        result.time = times if rows == len(times) else times[:rows].copy()
        result.values = values if rows == len(values) else values[:rows].copy()
        result.wall_time = time.perf_counter() - wall0
        if rt is not None and len(step_times) > 1:
            dts = np.diff(step_times)
            rt.step_time_mean, rt.step_time_std, rt.step_time_max = float(dts.mean()), float(dts.std()), float(dts.max())
        result.realtime = rt
        result.order = order
        return result


def _file_identity(path) -> tuple:
    """What names the file at ``path`` (components with the same identity share one extraction): its
    device and inode (one stat; resolving the path cost ~30 us), or the resolved path if it cannot be
    read (the extraction then reports it)."""
    try:
        st = os.stat(path)
        return (st.st_dev, st.st_ino)
    except OSError:
        return (os.path.realpath(path),)


#: at most this share of the memory available may hold a run's recorded rows (they exist twice at
#: the end of a run: the recorder and the returned copy)
RECORD_MEMORY_SHARE = 0.5


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux MemAvailable), or None if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _check_memory(rows: int, columns: int) -> None:
    """Refuse, before the first step, a run whose recorded rows would not fit in memory."""
    need = 2 * rows * max(columns, 1) * 8
    avail = available_memory()
    if avail is not None and need > RECORD_MEMORY_SHARE * avail:
        raise ConfigurationError(f"the run would record {rows} rows x {columns} columns ({need / 2 ** 30:.3g} GiB with "
                                 f"the copy it returns), more than {RECORD_MEMORY_SHARE:.0%} of the "
                                 f"{avail / 2 ** 30:.3g} GiB of memory available; use a longer step, a shorter run or "
                                 "fewer recorded variables", "experiment")


def _stop_point(t: float, steps: int) -> None:
    """Raise Interrupted if a signal asked the run to stop (checked between phases and steps)."""
    if STOP.signal is not None:
        raise Interrupted(STOP.signal, t, steps)


def _phases(load_s: float, marks: list, n: int) -> dict:
    """Wall time of each phase of a run [s] and the set-up per FMU (load + instantiate + initialise) / n."""
    inst, init, step, release = (b - a for a, b in zip(marks, marks[1:]))
    return {"load_s": load_s, "instantiate_s": inst, "initialise_s": init, "step_loop_s": step,
            "release_s": release, "n_fmus": n, "setup_per_fmu_s": (load_s + inst + init) / max(n, 1)}


def _checked_record(insts: dict, exp: Experiment) -> list:
    """The recorded (instance, variable) list of the run, after checking it and the bounds against the
    loaded interfaces."""
    record = recorded_variables({name: i.md.modelVariables for name, i in insts.items()}, exp)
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
    return record


class _Run:
    """Instantiation and initialisation of one run through fmpy's wrappers (the step loop then takes
    over with raw calls): the connection plan, the latest output values, the FMU call wrappers."""

    def __init__(self, insts: dict, system: System, exp: Experiment, record: list, values: np.ndarray):
        self.insts, self.exp, self.record, self.values = insts, exp, record, values
        self.router = {name: i.log for name, i in insts.items()}
        self.router["*"] = []
        self.callers = {name: Caller(i, self.router["*"]) for name, i in insts.items()}
        self.latest: dict = {}   # (src, type, vr) -> value
        # value-reference plans: per instance, per type -> (vrs, columns) of the recorded values
        self.rec_plan = defaultdict(lambda: defaultdict(lambda: ([], [])))
        for col, (a, b) in enumerate(record):
            v = insts[a].variables[b]
            vrs, cols = self.rec_plan[a][v.type]
            vrs.append(v.valueReference)
            cols.append(col)
        # connections: per destination -> [(src, type, src_vrs, dst_vrs)]; per source -> type -> vrs needed
        grouped = defaultdict(lambda: ([], []))
        for conn in system.connections:
            sv = insts[conn.start[0]].variables[conn.start[1]]
            dv = insts[conn.end[0]].variables[conn.end[1]]
            s_vrs, d_vrs = grouped[(conn.end[0], conn.start[0], sv.type)]
            s_vrs.append(sv.valueReference)
            d_vrs.append(dv.valueReference)
        self.in_plan = defaultdict(list)
        self.out_plan = defaultdict(lambda: defaultdict(list))
        for (dst, src, typ), (s_vrs, d_vrs) in grouped.items():
            self.in_plan[dst].append((src, typ, s_vrs, d_vrs))
            for vr in s_vrs:
                if vr not in self.out_plan[src][typ]:
                    self.out_plan[src][typ].append(vr)
        self.vr_names = {name: {(v.type, v.valueReference): v.name for v in i.md.modelVariables}
                         for name, i in insts.items()}

    def get(self, name, typ, vrs, t):
        inst = self.insts[name]
        fn = getattr(inst.slave, standards.method_name(inst.fmi, "Get", typ))
        return self.callers[name](standards.function_name(inst.fmi, "Get", typ), t, fn, vrs)

    def set(self, name, typ, vrs, vals, t):
        inst = self.insts[name]
        fn = getattr(inst.slave, standards.method_name(inst.fmi, "Set", typ))
        self.callers[name](standards.function_name(inst.fmi, "Set", typ), t, fn, vrs, vals)

    def instantiate(self, order, on_slave) -> None:
        classes = {2: slave_class(), 3: standards.slave_class()}
        t = float(self.exp.start_time)
        for i, name in enumerate(order):
            inst = self.insts[name]
            md = inst.md
            inst.slave = classes[inst.fmi](guid=md.guid, unzipDirectory=inst.unzip_dir,
                                           modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            if inst.kept:
                keep_loaded(inst.slave)
            if on_slave is not None:
                on_slave(inst.slave)
            path_before = list(sys.path)
            try:
                if inst.fmi == 2:
                    inst.callbacks = make_callbacks(inst, self.router)
                    self.callers[name]("fmi2Instantiate", t, inst.slave.instantiate, False, inst.callbacks,
                                       self.exp.logging_on)
                else:
                    inst.callbacks = standards.make_fmi3_logger(inst.log, name, self.router["*"])
                    self.callers[name]("fmi3InstantiateCoSimulation", t, standards.instantiate, inst.slave,
                                       inst.callbacks, self.exp.logging_on)
            finally:
                fmu_paths_last(_put_first(path_before, sys.path), scan=i == 0)
            inst.instantiated = True

    def initialise(self, order) -> None:
        """Set up, set parameters, enter initialisation; exit in causal order, each FMU on its
        upstream outputs; a final propagation sets every input before the first step."""
        exp, t = self.exp, float(self.exp.start_time)
        for name in order:
            inst = self.insts[name]
            if inst.fmi == 2:   # (FMI 3.0: the start and stop time go to fmi3EnterInitializationMode)
                self.callers[name]("fmi2SetupExperiment", t, inst.slave.setupExperiment, None, t, exp.stop_time)
            by_type = defaultdict(lambda: ([], []))
            for pname, pval in inst.component.parameters.items():
                v = inst.variables[pname]
                vrs, vals = by_type[v.type]
                vrs.append(v.valueReference)
                vals.append(checked_value(name, v, pval))
            for typ, (vrs, vals) in by_type.items():
                self.set(name, typ, vrs, vals, t)
            if inst.fmi == 2:
                self.callers[name]("fmi2EnterInitializationMode", t, inst.slave.enterInitializationMode)
            else:
                self.callers[name]("fmi3EnterInitializationMode", t, standards.enter_initialization_mode,
                                   inst.slave, t, exp.stop_time)
        zero = exp.initial_inputs is InitialInputs.ZERO
        for name in order:
            if not zero:
                self.apply_inputs(name, t)
            self.callers[name](f"fmi{self.insts[name].fmi}ExitInitializationMode", t,
                               self.insts[name].slave.exitInitializationMode)
            self.refresh_outputs(name, t)
        if zero:   # the first step sees 0 on every connected input (the outputs read stay recorded)
            for key in self.latest:
                self.latest[key] = {REAL: 0.0, INTEGER: 0, BOOLEAN: False}.get(key[1], "")
        for name in order:   # final propagation: inputs from FMUs later in the order
            self.apply_inputs(name, t)

    def refresh_outputs(self, name, t) -> None:
        for typ, vrs in self.out_plan[name].items():
            vals = self.get(name, typ, vrs, t)
            if self.exp.check_finite and typ == REAL and not all_finite(np.asarray(vals, dtype=float)):
                # blame the producer before a consumer rejects the value
                vr, val = next((vr, v) for vr, v in zip(vrs, vals) if not math.isfinite(v))
                raise DivergenceError(name, self.vr_names[name][(typ, vr)], float(val), t, log=self.insts[name].log)
            for vr, val in zip(vrs, vals):
                self.latest[(name, typ, vr)] = val

    def apply_inputs(self, name, t) -> None:
        for src, typ, s_vrs, d_vrs in self.in_plan[name]:
            vals = [self.latest.get((src, typ, vr)) for vr in s_vrs]
            if any(v is None for v in vals):
                continue  # upstream not initialised yet (only during initialisation)
            self.set(name, typ, d_vrs, vals, t)

    def record_row(self, k, t) -> None:
        for name, by_type in self.rec_plan.items():
            for typ, (vrs, cols) in by_type.items():
                vals = self.get(name, typ, vrs, t)
                if typ == STRING:
                    vals = [np.nan] * len(vals)
                self.values[k, cols] = vals
        if self.exp.check_finite or self.exp.bounds:
            check_row(self.insts, self.record, self.exp, self.values[k], t)


def _put_first(before: list, after: list) -> list:
    """The entries of sys.path ``after`` a call that the call added, or moved to the front (pythonfmu
    inserts the FMU's resources folder at position 0, again if it is there already)."""
    present = set(after)
    anchor = next((p for p in before if p in present), None)   # the first entry that was there before
    front = after[:after.index(anchor)] if anchor is not None else list(after)
    known = set(before)
    return front + [p for p in after if p not in known and p not in front]


def _release(insts: dict, order, terminate: bool) -> list:
    """Terminate and free every instance; the names of those abandoned because their FMU went fatal.

    FMI 2.0: after fmi2Fatal no function of that FMU may be called for any of its instances
    (pythonfmu 0.7.0 has already released the instance: freeing it again crashes the host)."""
    dead = {i.unzip_dir for i in insts.values() if i.fatal}
    abandoned = sorted(n for n, i in insts.items() if i.instantiated and i.unzip_dir in dead)
    for name in reversed(order):
        inst = insts[name]
        if not inst.instantiated or inst.unzip_dir in dead:
            continue
        try:
            if not inst.failed and terminate:
                inst.slave.terminate()
        except Exception:
            pass
        try:
            inst.slave.freeInstance()
        except Exception:
            pass
        inst.instantiated = False
    restore_fmpy_logger()
    return abandoned
