"""The communication-step loop: every FMI call of a step planned once, then made on raw buffers.

The plan of an instance is a list of :class:`GetCall` (read outputs into the shared buffer) and of
:class:`SetCall` (gather inputs from it and set them); :class:`Block` bundles one instance's plan
for the loop. The hot loop unpacks these records in their field order (a tuple unpack is the fastest
way to read them in CPython). Non-finite values are screened by :func:`all_finite` (one sum per
buffer or row) and pinned down exactly by :func:`check_row` / :meth:`StepLoop._blame`.
"""
from __future__ import annotations

import ctypes
import math
import time
from typing import NamedTuple

import numpy as np

from . import standards
from .errors import DivergenceError, FMUCallError, Interrupted, SimulationError
from .interrupt import STOP
from .system import BOOLEAN, INTEGER, REAL, STRING, Experiment


class GetCall(NamedTuple):
    """One ``fmi2Get<Type>`` of an instance after its doStep, straight into the shared buffer."""

    fn: object            # the raw ctypes function
    vrs: object           # ctypes array of value references
    n: int
    ptr: object           # ctypes array over buffer[first:first + n]
    function: str         # "fmi2GetReal", ... (for error messages)
    typ: str
    first: int            # first buffer slot
    needed: int           # the first `needed` values feed other FMUs (screened right after the call)


class SetCall(NamedTuple):
    """One ``fmi2Set<Type>`` of an instance before its doStep, gathered from the shared buffer."""

    fn: object
    vrs: object
    n: int
    ptr: object           # ctypes array over `stage`
    stage: np.ndarray     # the values to set, gathered by buffer.take(sources, out=stage)
    sources: np.ndarray   # buffer slots of the connected outputs
    buffer: np.ndarray
    function: str


class Block(NamedTuple):
    """One instance's part of a communication step."""

    name: str
    component: object     # the fmi2Component handle
    sets: list            # [SetCall]
    do_step: object       # the raw fmi2DoStep
    gets: list            # [GetCall]
    finite: list          # [(buffer view of the needed Reals, first slot, end slot)]


def all_finite(values) -> bool:
    """True when every value of the sequence (a numpy view or row) is finite: one sum, since any NaN
    or infinity makes ``total - total`` non-zero (so does an overflowing sum of finite values: the
    exact checks decide then). The one screen of the step loop."""
    total = sum(values.tolist())
    return total - total == 0.0


def check_row(insts: dict, record: list, exp: Experiment, row, t: float) -> None:
    """Raise DivergenceError for the first column of a recorded row that is not finite (Real
    variables, with ``exp.check_finite``) or outside its bound in ``exp.bounds`` (NaN included)."""
    for col, (a, b) in enumerate(record):
        val = row[col]
        if exp.check_finite and not math.isfinite(val) and insts[a].variables[b].type == REAL:
            raise DivergenceError(a, b, float(val), t, log=insts[a].log)
        bound = exp.bounds.get((a, b))
        if bound is not None and not abs(val) <= bound:
            raise DivergenceError(a, b, float(val), t, bound, log=insts[a].log)


class StepLoop:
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
        # per instance: its GetCall and SetCall records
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
                gets.append(GetCall(fn=fn, vrs=(ctypes.c_uint * len(vrs))(*vrs),
                                    n=len(vrs), ptr=ptr, function=label, typ=typ, first=off,
                                    needed=needed[name][typ]))
            self.gets[name] = gets
            self.finite[name] = [(self.buf[REAL][g.first:g.first + g.needed], g.first, g.first + g.needed)
                                 for g in gets if g.typ == REAL and g.needed and exp.check_finite]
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
                sets.append(SetCall(fn=fn, vrs=(ctypes.c_uint * len(dst_vrs))(*dst_vrs),
                                    n=len(dst_vrs), ptr=ptr, stage=stage, sources=np.array(src_slots, dtype=np.intp),
                                    buffer=self.buf[typ], function=label))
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
        blocks = [Block(name, comps[name], sets[name], do_steps[name], gets[name], finite[name]) for name in order]
        rec, rec_direct = self.rec, self.rec_direct
        check_rows = exp.check_finite or bool(exp.bounds)
        check_finite, all_real, real_cols = exp.check_finite, self.all_real, self.real_cols
        bounds = self.bounds
        strings = bool(self.string_links or self.string_cols)
        perf = time.perf_counter
        rec_buf, rec_src = rec[0][:2] if rec_direct else (None, None)
        cur, function, mark = None, "", 0
        wall_start = perf()
        self.wall_start = wall_start

        # The three parts of one FMU's communication step; Gauss-Seidel runs them FMU by FMU, Jacobi
        # each part for all FMUs. ``function`` names the call under way for the error handler below.
        def push(name, comp, sts, t):
            nonlocal function
            if strings:
                self._strings_in(name, t, callers)
            for fn, vrs, nv, ptr, stage, src, buf, function in sts:      # SetCall fields
                buf.take(src, out=stage)
                status = fn(comp, vrs, nv, ptr)
                if status > 1:
                    raise self._error(name, function, status, t, callers, mark)

        def advance(name, comp, step, t):
            nonlocal function
            function = "fmi2DoStep"       # (an FMI 3.0 FMU's name is put in by _error / _step_label)
            status = step(comp, t, h, 1)
            if status:
                if status > 1:
                    raise self._error(name, function, status, t, callers, mark)
                insts[name].log.append(f"[master] doStep returned warning at t = {t:g} s")

        def pull(name, comp, gts, fin, t):
            nonlocal function
            for fn, vrs, nv, ptr, function, typ, a, nn in gts:           # GetCall fields
                status = fn(comp, vrs, nv, ptr)
                if status > 1:
                    raise self._error(name, function, status, t, callers, mark)
            for view, a, b in fin:
                if not all_finite(view):   # a NaN or inf (or a finite overflow: _blame decides)
                    self._blame(name, a, b, t)
            if strings:
                self._strings_out(name, t, callers)

        stop = STOP
        try:
            for k in range(n):
                t = t0 + k * h
                self.t = t
                if stop.signal is not None:    # a signal asked to stop: here, between two steps
                    raise Interrupted(stop.signal, t, k)
                if gs:
                    for name, comp, sts, step, gts, fin in blocks:       # Block fields
                        cur, mark = name, len(run_log)
                        push(name, comp, sts, t)
                        advance(name, comp, step, t)
                        pull(name, comp, gts, fin, t + h)
                else:
                    for name, comp, sts, step, gts, fin in blocks:       # Block fields
                        cur, mark = name, len(run_log)
                        push(name, comp, sts, t)
                    for name, comp, sts, step, gts, fin in blocks:       # Block fields
                        cur, mark = name, len(run_log)
                        advance(name, comp, step, t)
                    for name, comp, sts, step, gts, fin in blocks:       # Block fields
                        cur, mark = name, len(run_log)
                        pull(name, comp, gts, fin, t + h)
                cur = None
                t = t0 + (k + 1) * h
                self.t = t
                row = values[k + 1]
                if rec_direct:
                    rec_buf.take(rec_src, out=row)      # the method: np.take's dispatch costs ~0.7 us
                else:
                    for buf, src, cols in rec:
                        row[cols] = buf[src]
                if check_rows:
                    bad = False
                    if check_finite:   # the screen; check_row does the exact per-value check
                        bad = not all_finite(row if all_real else row[real_cols])
                    if not bad and bounds:
                        for c, bound in bounds:
                            if not abs(row[c]) <= bound:      # NaN too, when check_finite is off
                                bad = True
                                break
                    if bad:
                        self.k_done = k + 1   # the row is complete: keep the values that broke the bound
                        check_row(insts, self.record, exp, row, t)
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
        for g in self.gets[name]:
            if g.typ == REAL and g.first == a:
                for j in range(b - a):
                    val = float(self.buf[REAL][a + j])
                    if not math.isfinite(val):
                        raise DivergenceError(name, self.vr_names[name][(REAL, g.vrs[j])], val, t,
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
            d = fmus.setdefault(name, {"doStep": 0.0, "get": 0.0, "set": 0.0, "calls": 0,
                                       "n_doStep": 0, "n_get": 0, "n_set": 0})
            d[kind] += secs / steps
            d["calls"] += calls
            d["n_" + kind] += calls
            fmi_total += secs
        loop = getattr(self, "loop_time", 0.0)
        return {"steps": self.k_done, "step_s": loop / steps,
                "doStep_s": sum(d["doStep"] for d in fmus.values()),
                "get_set_s": sum(d["get"] + d["set"] for d in fmus.values()),
                "master_s": max(loop - fmi_total, 0.0) / steps, "fmus": fmus}
