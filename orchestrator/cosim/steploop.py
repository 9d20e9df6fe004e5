"""The communication-step loop: every FMI call of a step planned once, then made on raw buffers.

The plan of an instance is a list of :class:`GetCall` (read outputs into the shared buffer) and of
:class:`SetCall` (gather inputs from it and set them). The loop itself is generated from these
records as straight-line code (:meth:`StepLoop.compile_loop`). Non-finite values are screened by
:func:`all_finite` (one sum per buffer or row) and pinned down exactly by :func:`check_row` /
:meth:`StepLoop._blame`.
"""
from __future__ import annotations

import ctypes
import functools
import math
import time
from typing import NamedTuple

import numpy as np

from . import standards
from .errors import DivergenceError, FMUCallError, Interrupted, SimulationError
from .interrupt import STOP
from .links import LinkChannel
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
    ptr: object           # ctypes array over `stage`, or over the buffer's slots when they are consecutive
    stage: np.ndarray | None    # the values to set, gathered by buffer.take(sources, out=stage)
    sources: np.ndarray | None  # buffer slots of the connected outputs (None: read in place through ptr)
    buffer: np.ndarray
    function: str


def all_finite(values) -> bool:
    """True when every value of the sequence (a numpy view or row) is finite: one sum, since any NaN
    or infinity makes ``total - total`` non-zero (so does an overflowing sum of finite values: the
    exact checks decide then). The one screen of the step loop."""
    total = sum(values.tolist())
    return total - total == 0.0


def timed(fn, acc: list):
    """``fn`` wrapped to add its wall time to ``acc[0]`` and count its calls in ``acc[1]`` (the profile)."""
    pc = time.perf_counter

    def call(*args, **kwargs):
        t = pc()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[0] += pc() - t
            acc[1] += 1
    return call


@functools.lru_cache(maxsize=None)
def timer_cost(calls: int = 50000) -> tuple[float, float]:
    """(inside, outside) [s]: what one call through :func:`timed` adds to the time it records, and to
    the time around it (the caller's share), measured once per process on a function of four
    arguments that does nothing; the profile takes both off what it reports."""
    def noop(a, b, c, d):
        return 0

    pc = time.perf_counter
    rng = range(calls)
    t = pc()
    for _ in rng:
        pass
    empty = pc() - t
    t = pc()
    for _ in rng:
        noop(1, 2, 3, 4)
    bare = pc() - t - empty
    acc = [0.0, 0]
    w = timed(noop, acc)
    t = pc()
    for _ in rng:
        w(1, 2, 3, 4)
    total = pc() - t - empty
    return max(acc[0] - bare, 0.0) / calls, max(total - acc[0], 0.0) / calls


@functools.lru_cache(maxsize=64)
def _compiled(src: str, label: str):
    """The code object of a generated loop's source (compiling it costs ~1 ms; runs of one system
    generate the same source, which depends only on the plan's names and sizes)."""
    return compile(src, label, "exec")


def _contiguous(idx) -> bool:
    """True if the integers ``idx`` (a sequence or array) are a, a+1, ..., b (non-empty)."""
    return len(idx) > 0 and bool(np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))))


def _channels(conns: list, initial: np.ndarray, n: int) -> list:
    """The link channels of one set call: its connections (in stage order) with an effect, grouped by
    (source instance, effect) -- one packet each."""
    groups: dict = {}
    for pos, conn in enumerate(conns):
        if conn.has_link_effect:
            groups.setdefault((conn.start[0], conn.link), []).append((pos, conn))
    out = []
    for (src, effect), members in groups.items():
        pos = [p for p, _ in members]
        label = f"{src} -> {members[0][1].end[0]}"
        variables = [f"{c.start[0]}.{c.start[1]} -> {c.end[0]}.{c.end[1]}" for _, c in members]
        out.append(LinkChannel(label, variables, effect, pos, initial[pos], n))
    return out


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
        # per instance: its GetCall and SetCall records; per (instance, set call) with link effects: its channels
        self.gets, self.sets, self.finite = {}, {}, {}
        self.links: dict = {}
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
            grouped = {typ: ([], [], []) for typ in self._CTYPE}
            for conn in connections:
                if conn.end[0] != name or conn in self.string_links:
                    continue
                sv = insts[conn.start[0]].variables[conn.start[1]]
                dv = insts[name].variables[conn.end[1]]
                src_slots, dst_vrs, conns = grouped[sv.type]
                src_slots.append(slot[(conn.start[0], sv.type, sv.valueReference)])
                dst_vrs.append(dv.valueReference)
                conns.append(conn)
            sets = []
            for typ, (src_slots, dst_vrs, conns) in grouped.items():
                if not dst_vrs:
                    continue
                # in the order of the buffer slots (the order of one set call does not matter to the FMU):
                # inputs fed by consecutive slots are set straight from the buffer, with nothing gathered
                # (unless a link effect changes some of them: those are set from the stage)
                pairs = sorted(zip(src_slots, dst_vrs, range(len(conns))))
                src_slots, dst_vrs = [a for a, _, _ in pairs], [b for _, b, _ in pairs]
                conns = [conns[i] for _, _, i in pairs]
                linked = any(c.has_link_effect for c in conns)
                buf, ctype = self.buf[typ], self._CTYPE[typ]
                if _contiguous(src_slots) and not linked:
                    stage, sources = None, None
                    ptr = (ctype * len(dst_vrs)).from_address(buf.ctypes.data + src_slots[0] * buf.itemsize)
                else:
                    stage, sources = np.zeros(len(dst_vrs), dtype=self._DTYPE[typ]), np.array(src_slots, dtype=np.intp)
                    ptr = (ctype * len(dst_vrs)).from_address(stage.ctypes.data)
                fmi = insts[name].fmi
                label = standards.function_name(fmi, "Set", typ)
                fn = standards.raw_call(fmi, "Set", typ, self._fn(slave, label, name), len(dst_vrs))
                sets.append(SetCall(fn=fn, vrs=(ctypes.c_uint * len(dst_vrs))(*dst_vrs), n=len(dst_vrs), ptr=ptr,
                                    stage=stage, sources=sources, buffer=buf, function=label))
                if linked:
                    self.links[(name, len(sets) - 1)] = _channels(conns, buf.take(sources), exp.n_steps)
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
        return timed(fn, self.timing.setdefault((name, function), [0.0, 0]))

    def run(self, n, t0, h, gs, rt, step_times, progress, callers, run_log) -> int:
        """Steps 0 .. n-1 (Gauss-Seidel if ``gs``, else Jacobi); returns the steps done. The loop is
        :meth:`compile_loop`'s straight-line code for this plan."""
        loop = self.compile_loop(gs, rt is not None, progress is not None)
        self.wall_start = time.perf_counter()
        try:
            return loop(self, n, t0, h, rt, step_times, progress, callers, run_log)
        finally:
            self.loop_time = time.perf_counter() - self.wall_start

    # The loop is generated once per plan as straight-line Python: every FMI call of a communication
    # step written out with its buffers, functions and labels bound as names of the generated
    # function's namespace, instead of loops over the plan records and calls of helper functions per
    # FMU (~0.5 us each in CPython). The source is only names and numbers from the plan, so it holds
    # nothing a user wrote. ``b`` (the FMU under way, -1 between FMUs), ``p`` (its call), ``m`` (the
    # run log's length when that FMU began) are kept for the error handler at the end.
    def compile_loop(self, gs: bool, realtime: bool, progress: bool):
        """The loop function of this plan; see the comment above."""
        ns: dict = {"STOP": STOP, "Interrupted": Interrupted, "SimulationError": SimulationError,
                    "all_finite": all_finite, "check_row": check_row, "len": len, "abs": abs,
                    "perf": time.perf_counter, "sleep": time.sleep, "max": max}
        names = list(self.order)
        labels = []                    # p -> the function name of that call
        parts = {i: {"push": [], "advance": [], "pull": []} for i in range(len(names))}
        strings = bool(self.string_links or self.string_cols)

        def call(label, line_fn):
            labels.append(label)
            return f"p = {len(labels) - 1}; " + line_fn

        for i, name in enumerate(names):
            ns[f"c{i}"] = self.insts[name].slave.component
            push, advance, pull = parts[i]["push"], parts[i]["advance"], parts[i]["pull"]
            if strings:
                push.append(f"S._strings_in({name!r}, t, callers)")
            for j, sc in enumerate(self.sets[name]):
                key = f"{i}_{j}"
                ns.update({f"st{key}": sc.buffer.take, f"ss{key}": sc.sources, f"sg{key}": sc.stage,
                           f"sf{key}": sc.fn, f"sv{key}": sc.vrs, f"sp{key}": sc.ptr})
                if sc.sources is not None:
                    push.append(f"st{key}(ss{key}, out=sg{key})")
                for c, channel in enumerate(self.links.get((name, j), ())):   # link effects (none: no line)
                    ns[f"lk{key}_{c}"] = channel.apply
                    push.append(f"lk{key}_{c}(k, sg{key})")
                push.append(call(sc.function, f"s = sf{key}(c{i}, sv{key}, {sc.n}, sp{key})"))
                push.append(f"if s > 1: raise S._error({name!r}, {sc.function!r}, s, t, callers, m)")
            ns[f"d{i}"] = self.do_steps[name]
            advance.append(call("fmi2DoStep", f"s = d{i}(c{i}, t, h, 1)"))
            advance.append("if s:")
            advance.append(f"    if s > 1: raise S._error({name!r}, 'fmi2DoStep', s, t, callers, m)")
            advance.append(f"    S.insts[{name!r}].log.append(f'[master] doStep returned warning at t = {{t:g}} s')")
            for j, g in enumerate(self.gets[name]):
                key = f"{i}_{j}"
                ns.update({f"gf{key}": g.fn, f"gv{key}": g.vrs, f"gp{key}": g.ptr})
                pull.append(call(g.function, f"s = gf{key}(c{i}, gv{key}, {g.n}, gp{key})"))
                pull.append(f"if s > 1: raise S._error({name!r}, {g.function!r}, s, t + h, callers, m)")
            for j, (view, a, b) in enumerate(self.finite[name]):
                ns[f"fv{i}_{j}"] = view
                pull.append(f"if not all_finite(fv{i}_{j}): S._blame({name!r}, {a}, {b}, t + h)")
            if strings:
                pull.append(f"S._strings_out({name!r}, t, callers)")

        def block(i, kinds):
            lines = [f"b = {i}; m = len(run_log)"]
            for kind in kinds:
                lines += parts[i][kind]
            return lines

        body = []
        if gs:
            for i in range(len(names)):
                body += block(i, ("push", "advance", "pull"))
        else:
            for kind in ("push", "advance", "pull"):
                for i in range(len(names)):
                    body += block(i, (kind,))
        exp = self.exp
        tail = ["b = -1", "t = t0 + (k + 1) * h", "S.t = t", "row = values[k + 1]"]
        if self.rec_direct:
            ns["rtake"], ns["rsrc"] = self.rec[0][0].take, self.rec[0][1]
            tail.append("rtake(rsrc, out=row)")        # the method: np.take's dispatch costs ~0.7 us
        else:
            for j, (buf, src, cols) in enumerate(self.rec):
                ns[f"rb{j}"], ns[f"rs{j}"], ns[f"rc{j}"] = buf, src, cols
                if len(cols) == 1:
                    tail.append(f"row[{int(cols[0])}] = rb{j}[{int(src[0])}]")
                elif _contiguous(cols):
                    tail.append(f"rb{j}.take(rs{j}, out=row[{int(cols[0])}:{int(cols[-1]) + 1}])")
                else:
                    tail.append(f"row[rc{j}] = rb{j}[rs{j}]")
        checks = []
        if exp.check_finite:         # the screen; check_row does the exact per-value check
            ns["real_cols"] = self.real_cols
            if self.all_real:
                checks.append("bad = not all_finite(row)")
            elif _contiguous(self.real_cols):
                checks.append(f"bad = not all_finite(row[{int(self.real_cols[0])}:{int(self.real_cols[-1]) + 1}])")
            else:
                checks.append("bad = not all_finite(row[real_cols])")
        else:
            checks.append("bad = False")
        for j, (c, bound) in enumerate(self.bounds):
            ns[f"bd{j}"] = bound
            checks.append(f"if not bad and not abs(row[{c}]) <= bd{j}: bad = True")   # NaN too
        if exp.check_finite or self.bounds:
            tail += checks
            tail += ["if bad:",
                     "    S.k_done = k + 1   # the row is complete: keep the values that broke the bound",
                     "    check_row(S.insts, S.record, S.exp, row, t)"]
        tail.append("S.k_done = k + 1")
        if realtime:
            tail += ["target = wall_start + (k + 1) * h / rt.factor",
                     "now = perf()",
                     "step_times.append(now)",
                     "if now > target:",
                     "    rt.deadline_misses += 1",
                     "    rt.max_lateness = max(rt.max_lateness, now - target)",
                     "else:",
                     "    sleep(target - now)"]
        if progress:
            tail.append("progress(k + 1, n)")
        step = ["t = t0 + k * h", "S.t = t",
                "if stop.signal is not None:   # a signal asked to stop: here, between two steps",
                "    raise Interrupted(stop.signal, t, k)"] + body + tail
        src = ("def loop(S, n, t0, h, rt, step_times, progress, callers, run_log):\n"
               "    values, stop, wall_start = S.values, STOP, S.wall_start\n"
               "    b, p, m = -1, 0, 0\n"
               "    try:\n"
               "        for k in range(n):\n"
               + "".join(f"            {line}\n" for line in step)
               + "    except SimulationError:\n"
               "        raise\n"
               "    except Exception as exc:\n"
               "        if b < 0:\n"
               "            raise\n"
               "        raise S._crash(NAMES[b], LABELS[p], exc, callers, m) from None\n"
               "    return S.k_done\n")
        ns["NAMES"], ns["LABELS"] = names, labels
        exec(_compiled(src, f"<step loop {'GS' if gs else 'Jacobi'}>"), ns)  # noqa: S102 -- see above
        self.loop_source = src
        return ns["loop"]

    def link_report(self) -> list:
        """What every link with an effect did over the steps made (:meth:`.links.LinkChannel.report`)."""
        return [ch.report(self.k_done) for chans in self.links.values() for ch in chans]

    def _crash(self, name, function, exc, callers, mark):
        """FMUCallError for an exception (ctypes errors and the like) during ``function`` of ``name``."""
        self.insts[name].failed = True
        return FMUCallError(name, self._step_label(name, function), 3, self.t, callers[name]._lines(mark),
                            detail=f"{type(exc).__name__}: {exc}")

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
                        names = {(v.type, v.valueReference): v.name for v in self.insts[name].md.modelVariables}
                        raise DivergenceError(name, names[(REAL, g.vrs[j])], val, t,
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
        own share (the loop's time minus every FMI call). The timers' own cost (:func:`timer_cost`)
        is taken off both: each call's recorded time less the part inside its window, the master's
        less the part around it; ``timer_s`` says how much per step in all."""
        steps = max(self.k_done, 1)
        inside, outside = timer_cost()
        fmus = {}
        fmi_total, n_calls = 0.0, 0
        for (name, function), (secs, calls) in self.timing.items():
            kind = "doStep" if function.endswith("DoStep") else ("get" if "Get" in function else "set")
            d = fmus.setdefault(name, {"doStep": 0.0, "get": 0.0, "set": 0.0, "calls": 0,
                                       "n_doStep": 0, "n_get": 0, "n_set": 0})
            d[kind] += max(secs - calls * inside, 0.0) / steps
            d["calls"] += calls
            d["n_" + kind] += calls
            fmi_total += secs
            n_calls += calls
        loop = getattr(self, "loop_time", 0.0)
        return {"steps": self.k_done, "step_s": loop / steps,
                "doStep_s": sum(d["doStep"] for d in fmus.values()),
                "get_set_s": sum(d["get"] + d["set"] for d in fmus.values()),
                "master_s": max(loop - fmi_total - n_calls * outside, 0.0) / steps,
                "timer_s": n_calls * (inside + outside) / steps, "fmus": fmus}
