"""Performance figures of the co-simulation: ``auv-cosim bench [--json]``.

One call of :func:`run_benchmarks` measures, each figure the median of ``repeats`` repetitions
(after one warm-up run that is not counted), and returns one JSON-able dict, one key per figure:

``cosim_over_inprocess``   wall time of one mission through the five FMUs (Gauss-Seidel, the whole
                           ``run_cosim`` call) / the same mission in-process (``run_closed_loop``);
                           the two are timed alternately and the median of the per-pair ratios is taken.
``master_over_libcosim``   our master in Jacobi mode / libcosim, both from the same exported SSP file
                           to the same recorded variables (load + run, alternately timed).
``realtime_factor``        simulated seconds per wall second of one mission through the FMUs.
``cosim_over_inprocess_6dof``, ``realtime_factor_6dof``   the same two for the 6-DOF diving mission
                           (ASB adaptive, :class:`Mission6Config`) through the five 6-DOF FMUs.
``step_breakdown``         one communication step, mean wall time [s]: per FMU in doStep, get and
                           set, and the master's own bookkeeping (``Experiment(profile=True)``).
``reproduce_seconds``      wall time of the paper reproduction, only if ``auvcosim.orchestrator.study.reproduce``
                           provides an entry point; otherwise ``None`` and a note says why.
``sweep_efficiency``       speed-up of a ``sweep_runs``-run seed sweep from 1 to 2 local workers, / 2.

``targets`` holds the goals (issue 6), ``machine`` the CPU count and versions, ``notes`` anything
skipped. Each FMU is extracted once per process (the master's default; the sweep's workers do the same),
which is noted in the output. The figures are wall times on whatever machine runs them: they are not asserted anywhere.
"""
from __future__ import annotations

import importlib
import importlib.util
import inspect
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

from auvcosim.orchestrator.auv.auv_system import SIGNAL_MAP, auv_system, ensure_fmus, run_cosim
from auvcosim.orchestrator.auv.auv_system6 import run_cosim6
from auvcosim.orchestrator.auv.closed_loop import SIGNALS, MissionConfig, run_closed_loop
from auvcosim.orchestrator.auv.closed_loop6 import Mission6Config, run_closed_loop6
from auvcosim.orchestrator.auv.sweep import Engine, parse_sweep, run_sweep
from auvcosim.orchestrator.cosim.foreign import run_libcosim
from auvcosim.orchestrator.cosim.master import Algorithm, CoSimulation, Experiment, reuse_extractions
from auvcosim.orchestrator.cosim.ssp import export_ssp, load_ssp

TARGETS = {
    "cosim_over_inprocess": ("<=", 1.3),
    "master_over_libcosim": ("<=", 1.0),
    "realtime_factor": (">=", 2000.0),
    "sweep_efficiency": (">=", 0.85),
    "realtime_factor_6dof": (">=", 1000.0),
}


def machine() -> dict:
    import numpy

    info = {"cpu_count": os.cpu_count(), "python": platform.python_version(), "numpy": numpy.__version__,
            "platform": platform.platform()}
    try:
        info["cpu_affinity"] = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        pass
    try:
        info["load_average"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover
        pass
    return info


def _median(xs) -> float:
    return float(statistics.median(xs))


def _timed(fn, *args, **kwargs) -> tuple[float, object]:
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - t, out


def bench_cosim(cfg, fmus, repeats: int) -> dict:
    """cosim_over_inprocess, realtime_factor and their raw times."""

    run_closed_loop(cfg)
    run_cosim(cfg, fmus)                     # warm-up: imports, FMU extraction, first loads
    cos, inp, ratios = [], [], []
    for _ in range(repeats):
        a, (_, raw) = _timed(run_cosim, cfg, fmus)
        if raw.status != "ok":
            raise RuntimeError(f"benchmark mission failed: {raw.error}")
        b, _ = _timed(run_closed_loop, cfg)
        cos.append(a)
        inp.append(b)
        ratios.append(a / b)
    return {"cosim_over_inprocess": _median(ratios), "realtime_factor": cfg.duration / _median(cos),
            "cosim_s": _median(cos), "inprocess_s": _median(inp), "cosim_all_s": cos, "inprocess_all_s": inp}


def bench_cosim6(duration: float, fmus, repeats: int) -> dict:
    """cosim_over_inprocess_6dof and realtime_factor_6dof on the 6-DOF diving mission (ASB adaptive)."""
    cfg = Mission6Config(duration=duration)
    run_closed_loop6(cfg)
    run_cosim6(cfg, fmus)                    # warm-up
    cos, inp, ratios = [], [], []
    for _ in range(repeats):
        a, (_, raw) = _timed(run_cosim6, cfg, fmus)
        if raw.status != "ok":
            raise RuntimeError(f"6-DOF benchmark mission failed: {raw.error}")
        b, _ = _timed(run_closed_loop6, cfg)
        cos.append(a)
        inp.append(b)
        ratios.append(a / b)
    return {"cosim_over_inprocess_6dof": _median(ratios), "realtime_factor_6dof": duration / _median(cos),
            "cosim_6dof_s": _median(cos), "inprocess_6dof_s": _median(inp)}


def bench_step_breakdown(cfg, fmus, repeats: int) -> dict:
    """The profiled run with the median step time: per-FMU doStep/get/set and the master's share."""

    profiles = []
    for _ in range(repeats):
        _, raw = run_cosim(cfg, fmus, profile=True)
        profiles.append(raw.step_profile)
    profiles.sort(key=lambda p: p["step_s"])
    return profiles[len(profiles) // 2]


_TRIVIAL_SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class BenchTrivial(Fmi2Slave):
    """Three inputs, three outputs, a doStep that does nothing: the cost of pythonfmu's dispatch."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for i in (1, 2, 3):
            setattr(self, f"u{i}", 0.0)
            self.register_variable(Real(f"u{i}", causality=Fmi2Causality.input))
        for i in (1, 2, 3):
            setattr(self, f"y{i}", 0.0)
            self.register_variable(Real(f"y{i}", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return True
'''


def bench_fmi_floor(calls: int = 20000) -> dict:
    """Mean wall time of one raw fmi2SetReal(3) / fmi2DoStep / fmi2GetReal(3) call on a pythonfmu FMU
    that does nothing (built here with pythonfmu's own builder): the dispatch cost no master and no
    FMU code can avoid (C wrapper, GIL hand-over, Python method call, list conversion)."""
    import ctypes

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from pythonfmu.builder import FmuBuilder

    with tempfile.TemporaryDirectory(prefix="auvcosim-bench-floor-") as tmp:
        script = Path(tmp) / "bench_trivial.py"
        script.write_text(_TRIVIAL_SLAVE)
        fmu = FmuBuilder.build_FMU(script, dest=tmp)
        md = read_model_description(str(fmu))
        unzip = extract(str(fmu), unzipdir=str(Path(tmp) / "x"))
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName="floor")
        cycles = []
        for _ in range(21):               # instantiate + free: pythonfmu's own cost of loading an instance
            t = time.perf_counter()
            slave.instantiate()
            slave.fmi2FreeInstance(slave.component)
            cycles.append(time.perf_counter() - t)
        slave.instantiate()
        try:
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            c = slave.component
            vin, vout = (ctypes.c_uint * 3)(0, 1, 2), (ctypes.c_uint * 3)(3, 4, 5)
            vals, out = (ctypes.c_double * 3)(1.0, 2.0, 3.0), (ctypes.c_double * 3)()
            fns = slave._functions
            do_step, get, put = fns["fmi2DoStep"], fns["fmi2GetReal"], fns["fmi2SetReal"]
            res = {}
            for key, call in (("set_s", lambda k: put(c, vin, 3, vals)),
                              ("doStep_s", lambda k: do_step(c, k * 0.5, 0.5, 1)),
                              ("get_s", lambda k: get(c, vout, 3, out))):
                t = time.perf_counter()
                for k in range(calls):
                    call(k)
                res[key] = (time.perf_counter() - t) / calls
            slave.terminate()
        finally:
            slave.freeInstance()
    res["call_s"] = (res["set_s"] + res["doStep_s"] + res["get_s"]) / 3.0
    res["instantiate_s"] = statistics.median(cycles[1:])
    return res


def fmi_floor_figures(floor: dict, breakdown: dict, inprocess_s: float, n_steps: int) -> dict:
    """What the dispatch floor implies for the mission: FMI calls per step (from the profiled run) times
    the mean trivial call, plus one trivial instantiation per FMU, and the cosim_over_inprocess no master
    could beat with pythonfmu FMUs (in-process time + that alone: no master, no FMU-side code)."""
    calls_per_step = sum(d["calls"] for d in breakdown["fmus"].values()) / max(breakdown["steps"], 1)
    dispatch_s = calls_per_step * floor["call_s"] * n_steps + len(breakdown["fmus"]) * floor["instantiate_s"]
    return {"fmi_calls_per_step": calls_per_step, "fmi_dispatch_per_mission_s": dispatch_s,
            "cosim_over_inprocess_floor": (inprocess_s + dispatch_s) / inprocess_s}


def bench_libcosim(cfg, fmus, repeats: int) -> dict:
    """master_over_libcosim: both hosts from the same SSP file to the same recorded variables."""
    from dataclasses import replace

    variables = tuple(rv for rv in (SIGNAL_MAP[n] for n in SIGNALS[1:]) if rv[1] != "finished")  # Real/Integer
    with tempfile.TemporaryDirectory(prefix="auvcosim-bench-") as tmp:
        tmp = Path(tmp)
        ssp = export_ssp(auv_system(cfg, fmus), Experiment(stop_time=cfg.duration, step_size=cfg.step,
                                                           algorithm=Algorithm.JACOBI, record=variables),
                         tmp / "auv.ssp")

        def ours(i):
            system, exp = load_ssp(ssp, tmp / f"x{i}")
            res = CoSimulation(system).run(replace(exp, record=variables))
            if res.status != "ok":
                raise RuntimeError(f"benchmark SSP run failed: {res.error}")
            return res

        def theirs():
            return run_libcosim(ssp, cfg.duration, cfg.step, variables)

        ours(-1)
        theirs()
        mine, lib, ratios = [], [], []
        for i in range(repeats):
            a, _ = _timed(ours, i)
            b, _ = _timed(theirs)
            mine.append(a)
            lib.append(b)
            ratios.append(a / b)
    return {"master_over_libcosim": _median(ratios), "master_jacobi_s": _median(mine), "libcosim_s": _median(lib)}


def bench_sweep(fmu_dir, runs: int, duration: float, repeats: int) -> dict:
    """sweep_efficiency: a ``runs``-seed sweep of ``duration``-second noisy missions, 1 and 2 workers."""

    spec = parse_sweep({"name": "bench", "n_seeds": runs, "run": {"duration": duration}})
    one, two, eff = [], [], []
    for _ in range(repeats):
        r1 = run_sweep(spec, engine=Engine.POOL, workers=1, fmu_dir=fmu_dir, progress=False)
        r2 = run_sweep(spec, engine=Engine.POOL, workers=2, fmu_dir=fmu_dir, progress=False)
        if r1.to_csv() != r2.to_csv():
            raise RuntimeError("the sweep gave different tables with 1 and 2 workers")
        one.append(r1.wall_time)
        two.append(r2.wall_time)
        eff.append(r1.wall_time / r2.wall_time / 2.0)
    return {"sweep_efficiency": _median(eff), "sweep_1_worker_s": _median(one), "sweep_2_workers_s": _median(two),
            "sweep_runs": runs, "sweep_mission_s": duration}


def bench_reproduce(fmu_dir) -> tuple[float | None, str | None]:
    """Wall time of the reproduction's entry point, if the module and a known entry point exist."""
    name = "auvcosim.orchestrator.study.reproduce"
    if importlib.util.find_spec(name) is None:
        return None, f"reproduce_seconds skipped: {name} does not exist yet"
    try:
        mod = importlib.import_module(name)
    except Exception as exc:  # noqa: BLE001 -- a module being written may not import yet
        return None, f"reproduce_seconds skipped: importing {name} failed ({type(exc).__name__}: {exc})"
    for entry in ("run_reproduction", "reproduce"):
        fn = getattr(mod, entry, None)
        if callable(fn):
            break
    else:
        return None, f"reproduce_seconds skipped: {name} has no run_reproduction() or reproduce() yet"
    params = inspect.signature(fn).parameters
    with tempfile.TemporaryDirectory(prefix="auvcosim-bench-repro-") as tmp:
        kwargs = {}
        for key, value in (("out_dir", tmp), ("out", tmp), ("fmu_dir", fmu_dir), ("progress", None)):
            if key in params:
                kwargs[key] = value
        try:
            seconds, _ = _timed(fn, **kwargs)
        except Exception as exc:  # noqa: BLE001 -- reported, the other figures stand
            return None, f"reproduce_seconds skipped: {entry}() failed ({type(exc).__name__}: {exc})"
    return seconds, None


def run_benchmarks(repeats: int = 5, duration: float = 400.0, sweep_runs: int = 40,
                   sweep_duration: float = 400.0, sweep_repeats: int | None = None, fmu_dir=None,
                   libcosim: bool = True, sweep: bool = True, reproduce: bool = True) -> dict:
    """Measure every figure (see the module docstring); returns a JSON-able dict."""

    if repeats < 1:
        raise ValueError(f"repeats = {repeats!r} must be >= 1")

    fmus = ensure_fmus(fmu_dir)
    fmu_dir = str(Path(next(iter(fmus.values()))).parent)
    with reuse_extractions():   # the default, stated: the figures are for FMUs extracted once per process
        out = _run_benchmarks(fmus, fmu_dir, MissionConfig(duration=duration), repeats, sweep_runs, sweep_duration,
                              sweep_repeats, libcosim, sweep)
    out["reproduce_seconds"] = None
    if reproduce:
        seconds, note = bench_reproduce(fmu_dir)
        out["reproduce_seconds"] = seconds
        if note:
            out["notes"].append(note)
    else:
        out["notes"].append("reproduce_seconds skipped on request")
    return out


def _run_benchmarks(fmus, fmu_dir, cfg, repeats, sweep_runs, sweep_duration, sweep_repeats, libcosim, sweep) -> dict:
    duration = cfg.duration
    out = {"repeats": repeats, "mission_s": duration, "targets": {k: list(v) for k, v in TARGETS.items()},
           "machine": machine(), "notes": ["each FMU extracted once per content, shared by all processes (the master's default)"]}
    out.update(bench_cosim(cfg, fmus, repeats))
    out.update(bench_cosim6(duration, fmus, repeats))
    out["step_breakdown"] = bench_step_breakdown(cfg, fmus, repeats)
    try:
        out["fmi_floor"] = bench_fmi_floor()
        out.update(fmi_floor_figures(out["fmi_floor"], out["step_breakdown"], out["inprocess_s"], cfg.n_steps))
    except Exception as exc:  # noqa: BLE001 -- reported, the other figures stand
        out["notes"].append(f"fmi floor skipped: {type(exc).__name__}: {exc}")
    out["master_over_libcosim"] = None
    if libcosim:
        if importlib.util.find_spec("libcosimpy") is None:
            out["notes"].append("master_over_libcosim skipped: libcosimpy is not installed")
        else:
            out.update(bench_libcosim(cfg, fmus, repeats))
    else:
        out["notes"].append("master_over_libcosim skipped on request")
    out["sweep_efficiency"] = None
    if sweep:
        out.update(bench_sweep(fmu_dir, sweep_runs, sweep_duration, sweep_repeats or min(repeats, 3)))
    else:
        out["notes"].append("sweep_efficiency skipped on request")
    return out


def format_table(res: dict) -> str:
    """The figures with their targets, the step breakdown and the machine, as text."""
    lines = [f"{'figure':<24} {'value':>12} {'target':>10}  ok", "-" * 54]
    for key in ("cosim_over_inprocess", "master_over_libcosim", "realtime_factor", "sweep_efficiency",
                "reproduce_seconds", "cosim_over_inprocess_6dof", "realtime_factor_6dof"):
        val = res.get(key)
        target = TARGETS.get(key)
        tgt = f"{target[0]} {target[1]:g}" if target else ""
        if val is None:
            lines.append(f"{key:<24} {'skipped':>12} {tgt:>10}")
            continue
        ok = ""
        if target:
            ok = "yes" if (val <= target[1] if target[0] == "<=" else val >= target[1]) else "NO"
        lines.append(f"{key:<24} {val:>12.4g} {tgt:>10}  {ok}")
    lines.append("")
    lines.append(f"one mission ({res['mission_s']:g} s): through the FMUs {res['cosim_s']:.3f} s, "
                 f"in-process {res['inprocess_s']:.3f} s (medians of {res['repeats']})")
    if res.get("cosim_6dof_s") is not None:
        lines.append(f"the 6-DOF diving mission: through the 6-DOF FMUs {res['cosim_6dof_s']:.3f} s, "
                     f"in-process {res['inprocess_6dof_s']:.3f} s")
    if res.get("master_jacobi_s") is not None:
        lines.append(f"SSP, Jacobi: our master {res['master_jacobi_s']:.3f} s, libcosim {res['libcosim_s']:.3f} s")
    if res.get("sweep_1_worker_s") is not None:
        lines.append(f"sweep of {res['sweep_runs']} x {res['sweep_mission_s']:g} s: 1 worker "
                     f"{res['sweep_1_worker_s']:.2f} s, 2 workers {res['sweep_2_workers_s']:.2f} s")
    fl = res.get("fmi_floor")
    if fl:
        lines.append(f"pythonfmu dispatch floor (an FMU that does nothing, raw calls): set {fl['set_s'] * 1e6:.2f}, "
                     f"doStep {fl['doStep_s'] * 1e6:.2f}, get {fl['get_s'] * 1e6:.2f} us per call, "
                     f"instantiate+free {fl['instantiate_s'] * 1e3:.2f} ms; {res['fmi_calls_per_step']:.0f} calls "
                     f"per step and one instance per FMU = {res['fmi_dispatch_per_mission_s']:.3f} s per mission "
                     f"-> cosim_over_inprocess cannot go below {res['cosim_over_inprocess_floor']:.2f} "
                     f"with pythonfmu 0.7.0 FMUs")
    sb = res.get("step_breakdown")
    if sb:
        lines.append("")
        lines.append(f"one communication step: {sb['step_s'] * 1e6:.1f} us = doStep {sb['doStep_s'] * 1e6:.1f} + "
                     f"get/set {sb['get_set_s'] * 1e6:.1f} + master {sb['master_s'] * 1e6:.1f} us")
        lines.append(f"  {'FMU':<12} {'doStep us':>10} {'get us':>8} {'set us':>8}")
        for name, d in sb["fmus"].items():
            lines.append(f"  {name:<12} {d['doStep'] * 1e6:>10.1f} {d['get'] * 1e6:>8.1f} {d['set'] * 1e6:>8.1f}")
    m = res["machine"]
    lines.append("")
    lines.append(f"machine: {m['cpu_count']} CPUs, Python {m['python']}, numpy {m['numpy']}, {m['platform']}"
                 + (f", load {m['load_average']}" if "load_average" in m else ""))
    for note in res.get("notes", []):
        lines.append(f"note: {note}")
    return "\n".join(lines)


def add_bench_arguments(parser) -> None:
    """The options of ``auv-cosim bench`` on an argparse (sub)parser."""
    parser.add_argument("--json", action="store_true", help="print the figures as JSON instead of a table")
    parser.add_argument("--repeats", type=int, default=5, help="repetitions per figure (median), default 5")
    parser.add_argument("--duration", type=float, default=400.0, help="mission length [s], default 400")
    parser.add_argument("--sweep-runs", type=int, default=40, help="runs of the sweep figure, default 40")
    parser.add_argument("--sweep-duration", type=float, default=400.0, help="mission length of the sweep runs [s]")
    parser.add_argument("--no-libcosim", action="store_true", help="skip master_over_libcosim")
    parser.add_argument("--no-sweep", action="store_true", help="skip sweep_efficiency")
    parser.add_argument("--no-reproduce", action="store_true", help="skip reproduce_seconds")
    parser.add_argument("--fmu-dir", default=None, help="where the FMUs are built (default: the cache)")


def bench_command(args) -> int:
    """Run the benchmarks for parsed ``args`` (see :func:`add_bench_arguments`) and print them."""
    res = run_benchmarks(repeats=args.repeats, duration=args.duration, sweep_runs=args.sweep_runs,
                         sweep_duration=args.sweep_duration, fmu_dir=args.fmu_dir, libcosim=not args.no_libcosim,
                         sweep=not args.no_sweep, reproduce=not args.no_reproduce)
    if args.json:
        print(json.dumps(res, indent=2, default=float))
    else:
        print(format_table(res))
    return 0


def bench_main(argv=None) -> int:
    """``auv-cosim bench [--json]``."""
    import argparse

    parser = argparse.ArgumentParser(prog="auv-cosim bench", description=__doc__.split("\n\n")[0])
    add_bench_arguments(parser)
    return bench_command(parser.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(bench_main())
