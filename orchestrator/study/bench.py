"""Performance figures of the co-simulation: ``auv-cosim bench [--json] [--scaling]``.

One call of :func:`run_benchmarks` measures, each figure the median of ``repeats`` repetitions
(after one warm-up run that is not counted), and returns one JSON-able dict, one key per figure:

``cosim_over_inprocess``   wall time of one mission through the five FMUs (Gauss-Seidel, the whole
                           ``run_cosim`` call) / the same mission in-process (``run_closed_loop``);
                           the two are timed alternately and the median of the per-pair ratios is taken.
``above_floor_per_step_s`` time per step above pythonfmu's dispatch floor, by item
                           (``above_floor_items_s``): each FMU's wrapper (its doStep less the trivial
                           doStep and less its model calls, timed inside the FMU: ``model_per_step_s``),
                           get/set less the trivial calls, the master.
``setup_per_fmu_s``        load + instantiate + initialise per FMU (``setup``: each phase).
``realtime_factor``        simulated seconds per wall second of one mission through the FMUs.
``cosim_over_inprocess_6dof``, ``realtime_factor_6dof``   the same two for the 6-DOF diving mission
                           (ASB adaptive, :class:`Mission6Config`) through the five 6-DOF FMUs.
``step_breakdown``         one communication step, mean wall time [s]: per FMU in doStep, get and
                           set, and the master's own bookkeeping (``Experiment(profile=True)``).
``reproduce_seconds``      wall time of the paper reproduction (``study.reproduce``).
``master_over_libcosim``   our master in Jacobi mode / libcosim, both from the same exported SSP file
                           to the same recorded variables (load + run, alternately timed).
``sweep_efficiency``       speed-up of a ``sweep_runs``-run seed sweep from 1 to 2 local workers, / 2.
                           Beside it, what it is made of: one run's median wall time alone and with two
                           side by side (``sweep_side_by_side``, their ratio: 1 on two independent cores),
                           and ``sweep_overhead_s``, the 2-worker sweep's time beyond half the sum of its
                           runs' own times (the workers' start-up before their first run, the last run
                           alone; the first runs' extra is inside the runs, see ``worker_first_run_s``).
``cli_startup_s``          wall time of ``auv-cosim --help`` in a fresh interpreter (what every command pays
                           before it does anything).
``worker_startup_s``       wall time of a fresh interpreter importing what a pool or Dask worker imports
                           before its first run (the sweep's task module); ``worker_first_run_s`` the first
                           run in such a process less a later one (loading the FMUs' code, the observer's
                           first exact discretisation). Both start-ups are what keeps ``sweep_efficiency``
                           below 1.
``scaling`` (``--scaling``) how cost grows: 400, 4 000 and 40 000 s missions, each in a fresh process
                           (time per step, peak resident memory against what is recorded), and a
                           1 000-run sweep on a local Dask cluster of 2 workers (runs/s, efficiency
                           against 1 worker, peak memory per worker, the fixed start-up apart), with
                           the estimated cost of a 10 000-run study (:func:`study_cost`).

``hil`` (``--hil``)        the costs of the split (ecos, :mod:`..cosim.proxyfmu`): per step and start-up
                           of ecos with every block in its process, with the controller isolated in
                           its own proxyfmu process, and with the controller on a booter over loopback
                           (127.0.0.1), beside our Jacobi master; each the median of ``repeats``
                           missions of ``duration``. ``--hil-realtime`` adds one ``duration`` mission
                           at 1x real time with the controller over loopback and its deadline misses
                           (it takes ``duration`` seconds of wall clock).

``targets`` holds the goals (:data:`TARGETS`), ``machine`` the CPU count, versions and load, ``notes``
anything skipped. Each FMU is extracted once per process (the master's default; the sweep's workers do the
same), which is noted in the output. The figures are wall times on whatever machine runs them: they are not
asserted anywhere.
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
from dataclasses import replace
from pathlib import Path

from auvcosim.orchestrator.auv.auv_system import auv_system, ensure_fmus, run_cosim
from auvcosim.orchestrator.auv.layout import SIGNALS, SIGNAL_MAP
from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
from auvcosim.orchestrator.auv.mission import Mission6Config, MissionConfig
from auvcosim.orchestrator.auv.sweep import Engine, parse_sweep, run_sweep
from auvcosim.orchestrator.cosim import limits
from auvcosim.orchestrator.cosim.foreign import run_libcosim
from auvcosim.orchestrator.cosim.master import Algorithm, CoSimulation, Experiment, reuse_extractions
from auvcosim.orchestrator.cosim.ssp import export_ssp, load_ssp

# The goals of the current round (issue 17); each is printed beside its figure.
TARGETS = {
    "cosim_over_inprocess": ("<=", 1.8),
    "above_floor_per_step_s": ("<=", 30e-6),
    "setup_per_fmu_s": ("<=", 2e-3),
    "realtime_factor": (">=", 3500.0),
    "reproduce_seconds": ("<=", 15.0),
    "master_over_libcosim": ("<=", 0.3),
    "sweep_efficiency": (">=", 0.9),
    "cli_startup_s": ("<=", 0.3),
    "realtime_factor_6dof": (">=", 1000.0),      # issue 12's goal for the 6-DOF mission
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


def _cosim_and_inprocess(cfg, fmus, repeats: int, what: str) -> tuple[list, list, list]:
    """The co-simulation and in-process wall times of ``repeats`` runs of mission ``cfg`` (3 or 6 DOF), each
    pair timed back to back after one warm-up of both, and their ratios; RuntimeError naming ``what`` when a
    co-simulation fails."""
    run_closed_loop(cfg)
    run_cosim(cfg, fmus)                     # warm-up: imports, FMU extraction, first loads
    cos, inp, ratios = [], [], []
    for _ in range(repeats):
        a, (_, raw) = _timed(run_cosim, cfg, fmus)
        if raw.status != "ok":
            raise RuntimeError(f"{what} failed: {raw.error}")
        b, _ = _timed(run_closed_loop, cfg)
        cos.append(a)
        inp.append(b)
        ratios.append(a / b)
    return cos, inp, ratios


def bench_cosim(cfg, fmus, repeats: int) -> dict:
    """cosim_over_inprocess, realtime_factor and their raw times."""
    cos, inp, ratios = _cosim_and_inprocess(cfg, fmus, repeats, "benchmark mission")
    return {"cosim_over_inprocess": _median(ratios), "realtime_factor": cfg.duration / _median(cos),
            "cosim_s": _median(cos), "inprocess_s": _median(inp), "cosim_all_s": cos, "inprocess_all_s": inp}


def bench_cosim6(duration: float, fmus, repeats: int) -> dict:
    """cosim_over_inprocess_6dof and realtime_factor_6dof on the 6-DOF diving mission (ASB adaptive)."""
    cos, inp, ratios = _cosim_and_inprocess(Mission6Config(duration=duration), fmus, repeats,
                                            "6-DOF benchmark mission")
    return {"cosim_over_inprocess_6dof": _median(ratios), "realtime_factor_6dof": duration / _median(cos),
            "cosim_6dof_s": _median(cos), "inprocess_6dof_s": _median(inp)}


def bench_step_breakdown(cfg, fmus, repeats: int) -> dict:
    """The profiled run with the median step time: per-FMU doStep/get/set and the master's share; and
    ``setup_per_fmu_s``, the median over the profiled runs of load + instantiate + initialise per FMU
    (with the median of each phase)."""

    profiles = []
    for _ in range(max(repeats, 3)):
        _, raw = run_cosim(cfg, fmus, profile=True)
        profiles.append(raw.step_profile)
    phases = {k: _median(p["phases"][k] for p in profiles)
              for k in ("load_s", "instantiate_s", "initialise_s", "release_s", "setup_per_fmu_s")}
    phases["n_fmus"] = profiles[0]["phases"]["n_fmus"]
    profiles.sort(key=lambda p: p["step_s"])
    return {"step_breakdown": profiles[len(profiles) // 2], "setup": phases,
            "setup_per_fmu_s": phases["setup_per_fmu_s"]}


# The model calls each FMU's doStep makes, as attributes reached from the FMU's private slave module
# (``P.slave``): names it imported, or ``module.function`` of a models module it imported as a module.
MODEL_CALLS = {
    "plant": ("integrate_step", "nu_dot"),
    "sensors": ("AuvSensors._measure",),        # sensor_step_with, held by the slave class (blocks.sensing.KeptGenerators)
    "observer": ("ob.acceleration_correction", "ob.observer_step", "ob.kalman_step", "ob.acc_observer_step"),
    "guidance": ("gd.guidance_sample", "gd.guidance_propagate"),
    "controller": ("ctl.controller_step",),
}


def bench_model_time(cfg, fmus, repeats: int) -> dict:
    """Inside the FMUs: per FMU and step, the seconds its doStep spends in the model calls
    (:data:`MODEL_CALLS`, each timed by a wrapper on the FMU's own private copy of the function, the
    wrapper's cost subtracted) and, in the same profiled runs, its doStep and doStep count. The median
    over ``repeats`` runs of the mission. The FMUs must have run in this process before (their private
    modules are found in ``sys.modules`` from the entry module their ``slavemodule.txt`` names)."""
    from auvcosim.orchestrator.cosim.extraction import EXTRACTED
    from auvcosim.orchestrator.cosim.steploop import timed, timer_cost

    inside, outside = timer_cost()   # the timer's share inside what it records, and around it (in doStep)
    targets = {}
    for name, paths in MODEL_CALLS.items():
        entry = (EXTRACTED.folder(fmus[name]) / "resources" / "slavemodule.txt").read_text().split()[0]
        classes = [v for v in vars(sys.modules.get(entry, sys)).values()
                   if isinstance(v, type) and hasattr(v, "INTERFACE")]
        slave_mod = sys.modules.get(classes[0].__module__) if classes else None
        if slave_mod is None:
            raise RuntimeError(f"the {name} FMU's slave module is not loaded in this process")
        for path in paths:
            *owner, attr = path.split(".")
            obj = slave_mod
            for part in owner:
                obj = getattr(obj, part)
            targets[(name, path)] = (obj, attr)
    from dataclasses import replace

    def patched_run(c):
        accs = {key: [0.0, 0] for key in targets}
        saved = [(obj, attr, inspect.getattr_static(obj, attr)) for obj, attr in targets.values()]
        try:
            for key, (obj, attr) in targets.items():
                wrapper = timed(getattr(obj, attr), accs[key])
                static = isinstance(inspect.getattr_static(obj, attr), staticmethod)
                setattr(obj, attr, staticmethod(wrapper) if static else wrapper)
            _, raw = run_cosim(c, fmus, profile=True)
        finally:
            for obj, attr, fn in saved:
                setattr(obj, attr, fn)
        return raw.step_profile, {name: (sum(accs[(name, p)][0] for p in paths) - sum(accs[(name, p)][1] for p in paths)
                                         * inside, sum(accs[(name, p)][1] for p in paths))
                                  for name, paths in MODEL_CALLS.items()}

    one = replace(cfg, duration=cfg.step)     # initialisation and one step: what the step loop does not do
    per_run = []
    for _ in range(repeats):
        prof1, model1 = patched_run(one)
        prof, model = patched_run(cfg)
        steps = max(prof["steps"], 2)
        run = {}
        for name, d in prof["fmus"].items():
            if name not in model:
                continue
            secs = model[name][0] - model1[name][0]               # the model calls of steps 2 .. n
            calls = model[name][1] - (model1[name][1] if steps > 1 else 0)
            run[name] = {"model_s": max(secs, 0.0) / (steps - 1),
                         "doStep_s": d["doStep"] - model[name][1] * (inside + outside) / steps,
                         "n_doStep": d["n_doStep"] / steps, "model_calls": calls / (steps - 1)}
        per_run.append(run)
    out = {name: {k: _median(r[name][k] for r in per_run) for k in per_run[0][name]} for name in per_run[0]}
    out["timer_overhead_s"] = inside + outside
    return out


def above_floor_figures(breakdown: dict, floor: dict, model: dict) -> dict:
    """Time per step above pythonfmu's dispatch floor, by item: each FMU's wrapper (its doStep less the
    trivial doStep and less its model calls, both timed inside the FMU in the same runs: ``model``, from
    :func:`bench_model_time`), get/set less the trivial calls (``breakdown``, the unpatched profiled run)
    and the master's own bookkeeping (all of it above the floor). ``above_floor_per_step_s`` is their sum."""
    items = {}
    get_set = 0.0
    steps = max(breakdown["steps"], 1)
    for name, d in breakdown["fmus"].items():
        m = model.get(name)
        if m is not None:
            items[f"wrapper_{name}"] = m["doStep_s"] - floor["doStep_s"] * m["n_doStep"] - m["model_s"]
        get_set += d["get"] + d["set"] - (floor["get_s"] * d["n_get"] + floor["set_s"] * d["n_set"]) / steps
    items["get_set"] = get_set
    items["master"] = breakdown["master_s"]
    return {"above_floor_items_s": items, "above_floor_per_step_s": sum(items.values())}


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
            nothing = lambda k: None  # noqa: E731 -- the harness alone: a loop calling a lambda
            t = time.perf_counter()
            for k in range(calls):
                nothing(k)
            harness = (time.perf_counter() - t) / calls
            for key, call in (("set_s", lambda k: put(c, vin, 3, vals)),
                              ("doStep_s", lambda k: do_step(c, k * 0.5, 0.5, 1)),
                              ("get_s", lambda k: get(c, vout, 3, out))):
                t = time.perf_counter()
                for k in range(calls):
                    call(k)
                res[key] = max((time.perf_counter() - t) / calls - harness, 0.0)
            slave.terminate()
        finally:
            slave.freeInstance()
    res["call_s"] = (res["set_s"] + res["doStep_s"] + res["get_s"]) / 3.0
    res["instantiate_s"] = statistics.median(cycles[1:])
    return res


def fmi_floor_figures(floor: dict, breakdown: dict, inprocess_s: float, n_steps: int, duration: float) -> dict:
    """What the dispatch floor implies for the mission: FMI calls per step (from the profiled run) times
    the mean trivial call, plus one trivial instantiation per FMU, and the cosim_over_inprocess no master
    could beat with pythonfmu FMUs (in-process time + that alone: no master, no FMU-side code), and
    the realtime_factor that follows from the same sum (``realtime_factor_floor``: the most any master
    could reach with these models and pythonfmu)."""
    calls_per_step = sum(d["calls"] for d in breakdown["fmus"].values()) / max(breakdown["steps"], 1)
    dispatch_s = calls_per_step * floor["call_s"] * n_steps + len(breakdown["fmus"]) * floor["instantiate_s"]
    return {"fmi_calls_per_step": calls_per_step, "fmi_dispatch_per_mission_s": dispatch_s,
            "cosim_over_inprocess_floor": (inprocess_s + dispatch_s) / inprocess_s,
            "realtime_factor_floor": duration / (inprocess_s + dispatch_s)}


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


def bench_hil(fmus, duration: float = 400.0, repeats: int = 3, realtime: bool = False) -> dict:
    """The costs of the split (see the module docstring ``hil``): per-step and start-up wall seconds per
    placement, the extra per step of an isolated and of a loopback-remote controller over in-process ecos."""
    from auvcosim.orchestrator.cosim.proxyfmu import Booter, Placement, port_in_use, run_ecos

    cfg = MissionConfig(duration=duration)
    system = auv_system(cfg, fmus)
    exp = Experiment(stop_time=duration, step_size=cfg.step, algorithm=Algorithm.JACOBI,
                     record=tuple(SIGNAL_MAP[n] for n in SIGNALS[1:]))
    port = next(p for p in range(19400, 19500) if not port_in_use(p))
    out = {"mission_s": duration, "steps": exp.n_steps, "repeats": repeats, "booter": f"127.0.0.1:{port}"}
    ours = []
    for _ in range(repeats + 1):
        ours.append(_timed(CoSimulation(system).run, exp)[0])
    out["ours_jacobi_per_step_s"] = _median(ours[1:]) / exp.n_steps
    with tempfile.TemporaryDirectory(prefix="auvcosim-bench-hil-") as tmp, Booter(port, tmp):
        places = {"inprocess": Placement(), "isolated": Placement(isolate=frozenset({"controller"})),
                  "remote": Placement.parse(False, [f"controller=127.0.0.1:{port}"])}
        for name, placement in places.items():
            starts, steps = [], []
            for _ in range(repeats):
                res = run_ecos(system, exp, placement, parameter_set="bench")
                if res.status != "ok":
                    raise RuntimeError(f"hil benchmark ({name}) failed: {res.error}")
                starts.append(res.phases["start_s"])
                steps.append(res.phases["step_s"] / exp.n_steps)
            out[name] = {"start_s": _median(starts), "per_step_s": _median(steps), "per_step_all_s": steps}
        for name in ("isolated", "remote"):
            out[f"{name}_extra_per_step_s"] = out[name]["per_step_s"] - out["inprocess"]["per_step_s"]
            out[f"{name}_extra_start_s"] = out[name]["start_s"] - out["inprocess"]["start_s"]
        if realtime:
            t = time.perf_counter()
            res = run_ecos(system, replace(exp, realtime_factor=1.0), places["remote"], parameter_set="bench")
            rt = res.realtime
            out["realtime_remote"] = {"status": str(res.status), "wall_s": time.perf_counter() - t,
                                      "deadline_misses": rt.deadline_misses if rt else None,
                                      "max_lateness_s": rt.max_lateness if rt else None,
                                      "step_time_mean_s": rt.step_time_mean if rt else None,
                                      "step_time_std_s": rt.step_time_std if rt else None,
                                      "step_time_max_s": rt.step_time_max if rt else None,
                                      "load_average_after": list(os.getloadavg())}
    return out


def bench_sweep(fmu_dir, runs: int, duration: float, repeats: int) -> dict:
    """sweep_efficiency: a ``runs``-seed sweep of ``duration``-second noisy missions, 1 and 2 workers."""

    spec = parse_sweep({"name": "bench", "n_seeds": runs, "run": {"duration": duration}})
    one, two, eff, run1, run2, overhead = [], [], [], [], [], []
    for _ in range(repeats):
        r1 = run_sweep(spec, engine=Engine.POOL, workers=1, fmu_dir=fmu_dir, progress=False)
        r2 = run_sweep(spec, engine=Engine.POOL, workers=2, fmu_dir=fmu_dir, progress=False)
        if r1.to_csv() != r2.to_csv():
            raise RuntimeError("the sweep gave different tables with 1 and 2 workers")
        one.append(r1.wall_time)
        two.append(r2.wall_time)
        eff.append(r1.wall_time / r2.wall_time / 2.0)
        run1.append(_median(list(r1.run_seconds.values())))
        run2.append(_median(list(r2.run_seconds.values())))
        overhead.append(r2.wall_time - sum(r2.run_seconds.values()) / 2.0)
    return {"sweep_efficiency": _median(eff), "sweep_1_worker_s": _median(one), "sweep_2_workers_s": _median(two),
            "sweep_runs": runs, "sweep_mission_s": duration, "sweep_efficiencies": eff,
            "sweep_run_1_worker_s": _median(run1), "sweep_run_2_workers_s": _median(run2),
            "sweep_side_by_side": _median([b / a for a, b in zip(run1, run2)]),
            "sweep_overhead_s": _median(overhead)}


#: what a pool or Dask worker imports before its first task: the module of the sweep's task function
WORKER_TASK_MODULE = "auvcosim.orchestrator.auv.sweep_task"
_FIRST_RUN = """
import sys, time
from auvcosim.orchestrator.auv.auv_system import run_cosim
from auvcosim.orchestrator.auv.mission import MissionConfig
from auvcosim.orchestrator.cosim.master import reuse_extractions
fmus = {k: v for k, v in (a.split("=", 1) for a in sys.argv[1:])}
times = []
with reuse_extractions():
    for _ in range(2):
        t = time.perf_counter()
        run_cosim(MissionConfig(duration=%r), fmus)
        times.append(time.perf_counter() - t)
print(times[0] - times[1])
"""


def _fresh(argv) -> float:
    """Wall time of ``python argv`` in a fresh interpreter (the process start included)."""
    import subprocess

    t = time.perf_counter()
    proc = subprocess.run([sys.executable, *argv], capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise RuntimeError(f"python {' '.join(argv)} failed: {proc.stderr.strip()[-500:]}")
    return wall


def bench_startup(fmus, repeats: int, duration: float = 20.0) -> dict:
    """cli_startup_s, worker_startup_s, worker_first_run_s: medians over ``repeats`` fresh processes."""
    import subprocess

    cli = [_fresh(["-m", "auvcosim.orchestrator.cli", "--help"]) for _ in range(repeats)]
    worker = [_fresh(["-c", f"import {WORKER_TASK_MODULE}"]) for _ in range(repeats)]
    first = []
    for _ in range(repeats):
        proc = subprocess.run([sys.executable, "-c", _FIRST_RUN % duration, *(f"{k}={v}" for k, v in fmus.items())],
                              capture_output=True, text=True, check=True)
        first.append(float(proc.stdout.split()[-1]))
    return {"cli_startup_s": _median(cli), "worker_startup_s": _median(worker), "worker_first_run_s": _median(first)}


# -- how cost grows ------------------------------------------------------------------------------

def mission_cost(duration: float, fmu_dir=None) -> dict:
    """One ``duration``-second mission through the FMUs in this process, after a warm-up of one 400 s
    mission (so every length is measured with the same warm caches: the first 400 s of a fresh process
    also fill the models' caches of matrix exponentials, ~80 us a step more, which is not a cost of the
    length): wall time, time per step (``loop_per_step_s``: less a one-step run, which is set-up and one
    step), the run's set-up (that one-step run's wall time), the recorded bytes, and the growth of the
    peak resident memory (``ru_maxrss``) the mission caused. Meant for a fresh process
    (:func:`bench_mission_lengths`), where the peak is the mission's own."""
    import resource

    fmus = ensure_fmus(fmu_dir)
    short = MissionConfig(duration=0.5)
    run_cosim(MissionConfig(duration=400.0), fmus)
    setup_s, _ = _timed(run_cosim, short, fmus)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    rss_before = _worker_memory()["rss_bytes"]
    cfg = MissionConfig(duration=duration)
    wall, (_, raw) = _timed(run_cosim, cfg, fmus)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    rss_after = _worker_memory()["rss_bytes"]            # the result (what was recorded) still held
    if raw.status != "ok":
        raise RuntimeError(f"the {duration:g} s mission failed: {raw.error}")
    steps = cfg.n_steps
    return {"duration_s": duration, "steps": steps, "wall_s": wall, "per_step_s": wall / steps,
            "loop_per_step_s": max(wall - setup_s, 0.0) / max(steps - 1, 1), "setup_s": setup_s,
            "recorded_bytes": int(raw.values.nbytes + raw.time.nbytes), "peak_rss_before_bytes": before,
            "peak_rss_bytes": peak, "peak_rss_growth_bytes": peak - before,
            "rss_growth_bytes": None if rss_before is None else rss_after - rss_before}


def bench_mission_lengths(fmu_dir, durations=(400.0, 4000.0, 40000.0)) -> dict:
    """:func:`mission_cost` of each duration in its own fresh Python process (a clean peak RSS), run
    one after the other. ``per_step_flatness``: the largest per-step loop time / the smallest."""
    import subprocess

    out = []
    for d in durations:
        code = ("import json, sys; from auvcosim.orchestrator.study.bench import mission_cost; "
                f"print(json.dumps(mission_cost({float(d)!r}, {str(fmu_dir)!r})))")
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"the {d:g} s mission process failed ({proc.returncode}): {proc.stderr[-2000:]}")
        out.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    per_step = [r["loop_per_step_s"] for r in out]
    flat = max(per_step) / min(per_step) if min(per_step) > 0 else None   # None: missions too short to tell
    return {"missions": out, "per_step_flatness": flat}


def _worker_memory() -> dict:
    """Peak and current resident memory of this (worker) process [bytes]."""
    import resource

    current = None
    try:
        with open("/proc/self/statm") as fh:
            current = int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):  # pragma: no cover - not Linux
        pass
    return {"peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024, "rss_bytes": current}


def _warm_worker(fmus: dict) -> float:
    """First run in a worker (imports, first FMU loads): a one-step mission; its wall time [s]."""
    t = time.perf_counter()
    run_cosim(MissionConfig(duration=0.5), {k: Path(v) for k, v in fmus.items()})
    return time.perf_counter() - t


def _dask_sweep(fmu_dir, runs: int, workers: int, duration: float) -> dict:
    """A ``runs``-seed sweep on a fresh local Dask cluster of ``workers`` single-threaded worker processes:
    the cluster's start-up and each worker's first run (the fixed costs) timed apart from the sweep."""
    from distributed import Client, LocalCluster

    fmus = {k: str(v) for k, v in ensure_fmus(fmu_dir).items()}
    spec = parse_sweep({"name": "bench-scaling", "n_seeds": runs, "run": {"duration": duration}})
    t = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        client.wait_for_workers(workers)
        start_s = time.perf_counter() - t
        warm = client.run(_warm_worker, fmus)
        mem0 = client.run(_worker_memory)
        res = run_sweep(spec, scheduler=client, fmu_dir=fmu_dir, progress=False)
        mem1 = client.run(_worker_memory)
    bad = [r for r in res.rows if r["status"] != "ok"]
    if bad:
        raise RuntimeError(f"{len(bad)} of {runs} sweep runs failed, e.g. {bad[0]}")
    per_worker = [{"peak_rss_bytes": mem1[w]["peak_rss_bytes"], "rss_after_warmup_bytes": mem0[w]["rss_bytes"],
                   "rss_after_bytes": mem1[w]["rss_bytes"]} for w in sorted(mem1)]
    return {"runs": runs, "workers": workers, "mission_s": duration, "wall_s": res.wall_time,
            "runs_per_s": runs / res.wall_time, "cluster_start_s": start_s,
            "worker_first_run_s": _median(warm.values()), "per_worker": per_worker, "table_csv": res.to_csv()}


def bench_runs(fmu_dir, runs: int = 1000, workers: int = 2, duration: float = 400.0,
               runs_one: int | None = None) -> dict:
    """Cost against the number of runs: a ``runs``-run Monte Carlo (noise seeds) through ``sweep`` on a local
    Dask cluster of ``workers`` workers, and ``runs_one`` (default ``runs // 5``) runs on one worker for the
    efficiency (runs/s with ``workers`` / (``workers`` x runs/s with one)); both clusters' fixed start-up
    (cluster, then each worker's first run) reported apart. The first ``runs_one`` rows of both tables
    must be equal (every run is deterministic)."""
    runs_one = max(1, runs_one or runs // 5)
    many = _dask_sweep(fmu_dir, runs, workers, duration)
    one = _dask_sweep(fmu_dir, runs_one, 1, duration)
    if many.pop("table_csv").splitlines()[:runs_one + 1] != one.pop("table_csv").splitlines():
        raise RuntimeError("the sweep gave different rows on 1 and on several Dask workers")
    per_run = 1.0 / one["runs_per_s"]
    return {"dask": many, "dask_one_worker": one, "per_run_s_one_worker": per_run,
            "dask_efficiency": many["runs_per_s"] / (workers * one["runs_per_s"]),
            "peak_rss_per_worker_bytes": max(w["peak_rss_bytes"] for w in many["per_worker"])}


def study_cost(n_runs: int, workers: int, scaling: dict) -> float:
    """Wall time [s] a ``n_runs``-run study would take on ``workers`` workers, from the measured figures:
    cluster start-up + one worker's first run + n_runs x the per-run cost on one worker / (workers x the
    measured efficiency). Valid while each worker has a core of its own (the measured efficiency is that
    of the measured worker count)."""
    d = scaling["runs"]
    fixed = d["dask"]["cluster_start_s"] + d["dask"]["worker_first_run_s"]
    return fixed + n_runs * d["per_run_s_one_worker"] / (workers * d["dask_efficiency"])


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
                   libcosim: bool = True, sweep: bool = True, reproduce: bool = True, scaling: bool = False,
                   scaling_durations=(400.0, 4000.0, 40000.0), scaling_runs: int = 1000,
                   scaling_workers: int = 2, scaling_runs_one: int | None = None, hil: bool = False,
                   hil_realtime: bool = False) -> dict:
    """Measure every figure (see the module docstring); returns a JSON-able dict. ``scaling`` adds
    ``scaling`` (how cost grows: :func:`bench_mission_lengths`, :func:`bench_runs`, minutes long)."""

    if repeats < 1:
        raise ValueError(f"repeats = {repeats!r} must be >= 1")

    fmus = ensure_fmus(fmu_dir)
    fmu_dir = str(Path(next(iter(fmus.values()))).parent)
    with reuse_extractions():   # the default, stated: the figures are for FMUs extracted once per process
        out = _run_benchmarks(fmus, fmu_dir, MissionConfig(duration=duration), repeats, sweep_runs, sweep_duration,
                              sweep_repeats, libcosim, sweep)
    if hil or hil_realtime:
        out["hil"] = bench_hil(fmus, duration, max(1, min(repeats, 3)), realtime=hil_realtime)
    else:
        out["notes"].append("hil (the split's costs) skipped: pass --hil, and --hil-realtime for the 1x mission")
    if scaling:
        out["scaling"] = {"mission_lengths": bench_mission_lengths(fmu_dir, scaling_durations),
                          "runs": bench_runs(fmu_dir, scaling_runs, scaling_workers, sweep_duration, scaling_runs_one)}
        out["scaling"]["study_10000_runs_s"] = {str(w): study_cost(10000, w, out["scaling"]) for w in (1, 2, 8, 32)}
    else:
        out["notes"].append("scaling skipped: pass --scaling (minutes)")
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
    out.update(bench_startup(fmus, repeats))
    out.update(bench_cosim(cfg, fmus, repeats))
    out.update(bench_cosim6(duration, fmus, repeats))
    out.update(bench_step_breakdown(cfg, fmus, repeats))
    out["model_per_step_s"] = bench_model_time(cfg, fmus, repeats)
    out["above_floor_per_step_s"] = None
    try:
        out["fmi_floor"] = bench_fmi_floor()
        out.update(fmi_floor_figures(out["fmi_floor"], out["step_breakdown"], out["inprocess_s"], cfg.n_steps,
                                       cfg.duration))
        out.update(above_floor_figures(out["step_breakdown"], out["fmi_floor"], out["model_per_step_s"]))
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
        out.update(bench_sweep(fmu_dir, sweep_runs, sweep_duration, sweep_repeats or repeats))   # each repeat alone ranged 0.82-1.04 on the 2-core VM
    else:
        out["notes"].append("sweep_efficiency skipped on request")
    return out


def _verdict(key: str, val) -> tuple[str, str]:
    target = TARGETS.get(key)
    if target is None:
        return "", ""
    op, goal = target
    tgt = f"{op} {goal * 1e6:g} us" if key.endswith("_per_step_s") else (
        f"{op} {goal * 1e3:g} ms" if key.endswith("_per_fmu_s") else f"{op} {goal:g}")
    if val is None:
        return tgt, ""
    return tgt, "yes" if (val <= goal if op == "<=" else val >= goal) else "NO"


def _shown(key: str, val) -> str:
    if key.endswith("_per_step_s"):
        return f"{val * 1e6:.1f} us"
    if key.endswith("_per_fmu_s"):
        return f"{val * 1e3:.2f} ms"
    return f"{val:.4g}"


def _mb(n) -> str:
    return "?" if n is None else f"{n / 2**20:.1f} MB"


def format_table(res: dict) -> str:
    """The figures with their targets, the step breakdown, the scaling and the machine, as text."""
    lines = [f"{'figure':<24} {'value':>12} {'target':>12}  ok", "-" * 56]
    keys = [k for k in TARGETS if k != "realtime_factor_6dof"] + ["cosim_over_inprocess_6dof", "realtime_factor_6dof"]
    for key in keys:
        val = res.get(key)
        tgt, ok = _verdict(key, val)
        shown = "skipped" if val is None else _shown(key, val)
        lines.append(f"{key:<24} {shown:>12} {tgt:>12}  {ok}")
    lines.append("")
    lines.append(f"one mission ({res['mission_s']:g} s): through the FMUs {res['cosim_s']:.3f} s, "
                 f"in-process {res['inprocess_s']:.3f} s (medians of {res['repeats']})")
    if res.get("cosim_6dof_s") is not None:
        lines.append(f"the 6-DOF diving mission: through the 6-DOF FMUs {res['cosim_6dof_s']:.3f} s, "
                     f"in-process {res['inprocess_6dof_s']:.3f} s")
    if res.get("master_jacobi_s") is not None:
        lines.append(f"SSP, Jacobi: our master {res['master_jacobi_s']:.3f} s, libcosim {res['libcosim_s']:.3f} s")
    if res.get("worker_startup_s") is not None:
        lines.append(f"a fresh sweep worker: imports {res['worker_startup_s']:.3f} s, its first run "
                     f"+{res['worker_first_run_s']:.3f} s over a later one")
    if res.get("sweep_1_worker_s") is not None:
        lines.append(f"sweep of {res['sweep_runs']} x {res['sweep_mission_s']:g} s: 1 worker "
                     f"{res['sweep_1_worker_s']:.2f} s, 2 workers {res['sweep_2_workers_s']:.2f} s "
                     f"(efficiency per repeat {', '.join(f'{e:.3f}' for e in res['sweep_efficiencies'])})")
        lines.append(f"  one run: {res['sweep_run_1_worker_s']:.3f} s alone, {res['sweep_run_2_workers_s']:.3f} s "
                     f"with two side by side (x{res['sweep_side_by_side']:.3f}); the 2-worker sweep's time beyond "
                     f"half its runs' (start-up, the last run alone): {res['sweep_overhead_s']:.3f} s")
    su = res.get("setup")
    if su:
        n = su["n_fmus"]
        lines.append(f"set-up per FMU {su['setup_per_fmu_s'] * 1e3:.2f} ms = load {su['load_s'] / n * 1e3:.2f} + "
                     f"instantiate {su['instantiate_s'] / n * 1e3:.2f} + initialise {su['initialise_s'] / n * 1e3:.2f} "
                     f"ms (release {su['release_s'] / n * 1e3:.2f} ms, not counted)")
    fl = res.get("fmi_floor")
    if fl:
        lines.append(f"pythonfmu dispatch floor (an FMU that does nothing, raw calls): set {fl['set_s'] * 1e6:.2f}, "
                     f"doStep {fl['doStep_s'] * 1e6:.2f}, get {fl['get_s'] * 1e6:.2f} us per call, "
                     f"instantiate+free {fl['instantiate_s'] * 1e3:.2f} ms; {res['fmi_calls_per_step']:.0f} calls "
                     f"per step and one instance per FMU = {res['fmi_dispatch_per_mission_s']:.3f} s per mission "
                     f"-> cosim_over_inprocess cannot go below {res['cosim_over_inprocess_floor']:.2f} "
                     f"nor realtime_factor above {res['realtime_factor_floor']:.0f} with pythonfmu 0.7.0 FMUs")
    items = res.get("above_floor_items_s")
    if items:
        target = TARGETS["above_floor_per_step_s"][1]
        lines.append(f"above the floor per step: {res['above_floor_per_step_s'] * 1e6:.1f} us "
                     f"(target <= {target * 1e6:g} us in all) = "
                     + ", ".join(f"{k} {v * 1e6:.1f}" for k, v in items.items()) + " us")
    mt = res.get("model_per_step_s")
    if mt:
        lines.append("inside the FMUs per step, doStep / its model calls: " + ", ".join(
            f"{k} {mt[k]['doStep_s'] * 1e6:.1f} / {mt[k]['model_s'] * 1e6:.1f}" for k in MODEL_CALLS if k in mt) + " us")
    sb = res.get("step_breakdown")
    if sb:
        lines.append("")
        lines.append(f"one communication step: {sb['step_s'] * 1e6:.1f} us = doStep {sb['doStep_s'] * 1e6:.1f} + "
                     f"get/set {sb['get_set_s'] * 1e6:.1f} + master {sb['master_s'] * 1e6:.1f} us")
        lines.append(f"  {'FMU':<12} {'doStep us':>10} {'get us':>8} {'set us':>8}")
        for name, d in sb["fmus"].items():
            lines.append(f"  {name:<12} {d['doStep'] * 1e6:>10.1f} {d['get'] * 1e6:>8.1f} {d['set'] * 1e6:>8.1f}")
    hil = res.get("hil")
    if hil:
        lines.append("")
        lines.append(f"the split in ecos ({hil['mission_s']:g} s, {hil['steps']} steps, Jacobi; our master "
                     f"{hil['ours_jacobi_per_step_s'] * 1e3:.3f} ms per step):")
        for name, what in (("inprocess", "every block in ecos's process"), ("isolated", "controller isolated"),
                           ("remote", f"controller on {hil['booter']}")):
            d = hil[name]
            lines.append(f"  {what:<32} {d['per_step_s'] * 1e3:7.3f} ms per step, start-up {d['start_s']:6.2f} s")
        lines.append(f"  extra per step: isolated {hil['isolated_extra_per_step_s'] * 1e3:.3f} ms, loopback-remote "
                     f"{hil['remote_extra_per_step_s'] * 1e3:.3f} ms")
        rt = hil.get("realtime_remote")
        if rt:
            lines.append(f"  1x real time, controller over loopback: {rt['status']}, {rt['deadline_misses']} deadline "
                         f"misses (max lateness {rt['max_lateness_s'] * 1e3:.2f} ms), step time "
                         f"{rt['step_time_mean_s'] * 1e3:.1f} +- {rt['step_time_std_s'] * 1e3:.2f} ms, wall {rt['wall_s']:.1f} s")
    sc = res.get("scaling")
    if sc:
        lines.append("")
        lines.append("how cost grows -- mission length (each in a fresh process):")
        for r in sc["mission_lengths"]["missions"]:
            lines.append(f"  {r['duration_s']:>8g} s: {r['steps']:>6} steps, {r['loop_per_step_s'] * 1e6:6.1f} us per step, "
                         f"peak RSS {_mb(r['peak_rss_bytes'])}; resident memory +{_mb(r['rss_growth_bytes'])} "
                         f"holding the {_mb(r['recorded_bytes'])} recorded")
        ru = sc["runs"]
        d, one = ru["dask"], ru["dask_one_worker"]
        lines.append(f"how cost grows -- number of runs (Dask, {d['mission_s']:g} s missions): {d['runs']} runs on "
                     f"{d['workers']} workers {d['wall_s']:.1f} s = {d['runs_per_s']:.2f} runs/s; {one['runs']} on 1 worker "
                     f"{one['runs_per_s']:.2f} runs/s ({ru['per_run_s_one_worker']:.3f} s per run); efficiency "
                     f"{ru['dask_efficiency']:.2f}; fixed: cluster start {d['cluster_start_s']:.2f} s, first run per "
                     f"worker {d['worker_first_run_s']:.2f} s; peak RSS per worker {_mb(ru['peak_rss_per_worker_bytes'])}")
        lines.append("  a 10 000-run study, estimated: " + ", ".join(
            f"{w} worker{'s' if w != '1' else ''} {t / 60:.1f} min" for w, t in sc["study_10000_runs_s"].items()))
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
    parser.add_argument("--repeats", type=limits.count(1, 1000), default=5, help="repetitions per figure (median), default 5")
    parser.add_argument("--duration", type=limits.duration, default=400.0,
                        help="mission length [s], default 400")
    parser.add_argument("--sweep-runs", type=limits.count(1, 100_000), default=40, help="runs of the sweep figure, default 40")
    parser.add_argument("--sweep-duration", type=limits.duration, default=400.0,
                        help="mission length of the sweep runs [s]")
    parser.add_argument("--no-libcosim", action="store_true", help="skip master_over_libcosim")
    parser.add_argument("--no-sweep", action="store_true", help="skip sweep_efficiency")
    parser.add_argument("--no-reproduce", action="store_true", help="skip reproduce_seconds")
    parser.add_argument("--fmu-dir", default=None, help="where the FMUs are built (default: the cache)")
    parser.add_argument("--scaling", action="store_true",
                        help="also measure how cost grows: missions of 400/4000/40000 s in fresh processes, and "
                             "a 1000-run sweep on a local Dask cluster of 2 workers (minutes)")
    parser.add_argument("--scaling-runs", type=limits.count(1, 100_000), default=1000, help="runs of the scaling sweep, default 1000")
    parser.add_argument("--scaling-workers", type=limits.workers, default=2, help="Dask workers of the scaling sweep, default 2")
    parser.add_argument("--hil", action="store_true",
                        help="also measure the split's costs in ecos: per step and start-up of an isolated and of "
                             "a loopback-remote controller against in-process (docs/hil.md)")
    parser.add_argument("--hil-realtime", action="store_true",
                        help="with --hil: one mission at 1x real time over loopback and its deadline misses "
                             "(takes the mission's length in wall clock, 400 s by default)")


def bench_command(args) -> int:
    """Run the benchmarks for parsed ``args`` (see :func:`add_bench_arguments`) and print them."""
    res = run_benchmarks(repeats=args.repeats, duration=args.duration, sweep_runs=args.sweep_runs,
                         sweep_duration=args.sweep_duration, fmu_dir=args.fmu_dir, libcosim=not args.no_libcosim,
                         sweep=not args.no_sweep, reproduce=not args.no_reproduce, scaling=args.scaling,
                         scaling_runs=args.scaling_runs, scaling_workers=args.scaling_workers,
                         hil=args.hil, hil_realtime=args.hil_realtime)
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
