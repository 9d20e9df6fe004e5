"""Endurance: many instantiate-run-free cycles of the five FMUs in one process, and a 100 000-step run,
with the resident memory (VmRSS of /proc/self/status) reported and bounded.

The 1000 cycles run in a spawned child process (a clean process whose memory is only theirs), started
when this module's first test asks for it, so they overlap with the long runs of the other tests.

Measured (pythonfmu 0.7.0, fmpy 0.3.32, 2 cores): one cycle of the five FMUs (fmi2Instantiate,
setupExperiment, initialisation, 2 doSteps, terminate, fmi2FreeInstance; libraries loaded once) takes
~27 ms (1000 cycles 27 s); RSS grows ~89 KB per cycle without levelling off (88 -> 166 MB from cycle
100 to 1000). Through ``CoSimulation.run`` a cycle costs ~80 ms (model descriptions, callbacks, library
loading per run), too slow for 1000 cycles in the budget. The
cause is in pythonfmu 0.7.0's wrapper, not in our FMUs: every fmi2Instantiate re-executes the slave
module (Py_CompileString + PyEval_EvalCode) and keeps a reference to the new class (one class object
with its functions per instantiation stays alive: counted below), and inserts the resources folder
into sys.path again (sys.path grows by one entry per instantiation). The slave *instances* are freed.
A host that instantiates the FMUs thousands of times in one process (a sweep) should therefore run
them in worker processes that are recycled.
"""
from __future__ import annotations

import gc
import multiprocessing as mp
import time
from pathlib import Path

import numpy as np
import pytest

from auvcosim.orchestrator.auv.auv_system import auv_system
from auvcosim.orchestrator.auv.mission import MissionConfig
from auvcosim.orchestrator.cosim.master import Component, Connection, CoSimulation, Experiment, System

CYCLES = 1000
WARMUP = 100
STEPS_PER_CYCLE = 2
MAX_GROWTH_PER_CYCLE_KB = 150.0      # measured 89 KB (pythonfmu 0.7.0 keeps each instantiation's class)
LONG_STEPS = 100_000
FIVE_FMU_STEPS = 2_000
MAX_FLAT_GROWTH_KB = 4096            # a long run must not grow beyond noise once warmed up


def rss_kb() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS in /proc/self/status")


def _cycles(conn, fmus: dict, cycles: int, steps: int) -> None:
    """Child process: ``cycles`` instantiate-run-free cycles of the five FMUs; sends the figures."""
    import sys

    import fmpy
    from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    from auvcosim.orchestrator.cosim.fmi import keep_loaded

    try:
        messages = []

        def log(env, instance, status, category, message):
            if status >= 2:
                messages.append(message.decode("utf-8", "replace"))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(log)
        cb.allocateMemory, cb.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
        slaves = []
        import tempfile

        root = Path(tempfile.mkdtemp(prefix="auvcosim-endurance-"))
        for name in ("plant", "sensors", "observer", "guidance", "controller"):
            unzip = fmpy.extract(str(fmus[name]), unzipdir=str(root / name))
            md = fmpy.read_model_description(unzip)
            slaves.append(FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name))
            # the five libraries stay loaded until exit, as the master keeps those of the extraction cache:
            # with pythonfmu 0.7.0 that needs the master's exit fix for each (fmi.keep_loaded), else its
            # interpreter guard is released twice at exit and the child may abort ("corrupted double-linked
            # list", seen once in a full suite; the FMU-side fix covers the first library only)
            keep_loaded(slaves[-1])
        samples, t0 = [], time.perf_counter()
        path0 = len(sys.path)
        for i in range(cycles + 1):
            if i % 50 == 0:
                gc.collect()
                samples.append((i, rss_kb(), time.perf_counter() - t0))
            if i == cycles:
                break
            for s in slaves:
                s.instantiate(callbacks=cb, loggingOn=True)
                s.setupExperiment(startTime=0.0)
                s.enterInitializationMode()
                s.exitInitializationMode()
            for k in range(steps):
                for s in slaves:
                    s.doStep(k * 0.5, 0.5)
            for s in slaves:
                s.terminate()
                s.fmi2FreeInstance(s.component)      # the library stays loaded: instances are what cycles
        gc.collect()
        objs = gc.get_objects()
        live = sum(1 for o in objs if type(o).__name__.startswith("Auv"))
        classes = sum(1 for o in objs if isinstance(o, type) and o.__name__.startswith("Auv"))
        conn.send({"samples": samples, "errors": messages, "live_instances": live, "classes": classes,
                   "sys_path_growth": len(sys.path) - path0})
        import shutil

        shutil.rmtree(root, ignore_errors=True)
    except BaseException as exc:  # noqa: BLE001 -- reported to the test
        conn.send({"exception": repr(exc)})
    finally:
        conn.close()


@pytest.fixture(scope="module")
def cycles_child(built_fmus):
    """Start the 1000 cycles in a spawned child now; the test collects the figures later."""
    ctx = mp.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_cycles, args=(send, dict(built_fmus), CYCLES, STEPS_PER_CYCLE), daemon=True)
    proc.start()
    send.close()
    yield proc, recv
    if proc.is_alive():
        proc.kill()
    proc.join()


@pytest.fixture(scope="module")
def relay_fmu(tmp_path_factory):
    from pythonfmu.builder import FmuBuilder

    here = Path(__file__).parents[1] / "cosim" / "fault_fmu" / "slave.py"
    return FmuBuilder.build_FMU(here, dest=tmp_path_factory.mktemp("relay"))


def _sampled_run(system: System, exp: Experiment, every: int):
    samples = []

    def progress(k, n):
        if k % every == 0:
            samples.append((k, rss_kb()))

    t0 = time.perf_counter()
    res = CoSimulation(system).run(exp, progress=progress)
    return res, samples, time.perf_counter() - t0


@pytest.mark.slow
def test_100000_steps_with_constant_memory(cycles_child, relay_fmu):
    """Two fault relays (fault off) in a loop through the generic master: 100 000 steps."""
    system = System((Component("a", str(relay_fmu)), Component("b", str(relay_fmu))),
                    (Connection(("a", "out1"), ("b", "in1")), Connection(("b", "out1"), ("a", "in1"))), ("a", "b"))
    exp = Experiment(stop_time=LONG_STEPS * 0.5, record=(("a", "out1"),))
    res, samples, wall = _sampled_run(system, exp, LONG_STEPS // 10)
    assert res.status == "ok", res.error
    assert len(res.time) == LONG_STEPS + 1
    growth = samples[-1][1] - samples[0][1]
    print(f"\n{LONG_STEPS} steps (2 relay FMUs): {wall:.1f} s wall, {wall / LONG_STEPS * 1e6:.0f} us/step; "
          f"RSS {samples[0][1] / 1024:.1f} MB at step {samples[0][0]} -> {samples[-1][1] / 1024:.1f} MB at "
          f"{samples[-1][0]} ({growth:+d} KB); samples {[s[1] for s in samples]}")
    assert growth < MAX_FLAT_GROWTH_KB


@pytest.mark.slow
def test_long_five_fmu_run_with_constant_memory(cycles_child, built_fmus):
    cfg = MissionConfig(duration=FIVE_FMU_STEPS * 0.5)
    exp = Experiment(stop_time=cfg.duration, record=(("plant", "x"), ("plant", "y"), ("controller", "tau_N")))
    res, samples, wall = _sampled_run(auv_system(cfg, built_fmus), exp, FIVE_FMU_STEPS // 10)
    assert res.status == "ok", res.error
    assert np.all(np.isfinite(res.values))
    growth = samples[-1][1] - samples[1][1]
    print(f"\n{FIVE_FMU_STEPS} steps (five FMUs): {wall:.1f} s wall, {wall / FIVE_FMU_STEPS * 1e3:.2f} ms/step; "
          f"RSS {[s[1] for s in samples]} KB ({growth:+d} KB after the first sample)")
    assert growth < MAX_FLAT_GROWTH_KB


@pytest.mark.slow
def test_1000_instantiate_run_free_cycles(cycles_child):
    proc, recv = cycles_child
    assert recv.poll(240.0), "the cycles child did not report within 240 s"
    fig = recv.recv()
    proc.join(30)
    assert "exception" not in fig, fig
    samples = fig["samples"]
    (i0, r0, t0), (i1, r1, t1) = next(s for s in samples if s[0] == WARMUP), samples[-1]
    per_cycle = (r1 - r0) / (i1 - i0)
    print(f"\n{CYCLES} cycles of the five FMUs ({STEPS_PER_CYCLE} steps each): {t1:.1f} s wall, "
          f"{t1 / CYCLES * 1e3:.1f} ms/cycle; RSS {samples[0][1] / 1024:.1f} MB before, {r0 / 1024:.1f} MB after "
          f"{WARMUP} (warm-up), {r1 / 1024:.1f} MB after {i1}: {per_cycle:.1f} KB/cycle after warm-up; "
          f"live slave instances {fig['live_instances']}, slave classes alive {fig['classes']}, "
          f"sys.path +{fig['sys_path_growth']}")
    print("  RSS samples (cycle, KB, s):", samples)
    assert i1 == CYCLES and fig["errors"] == []
    assert fig["live_instances"] == 0                          # every instance was freed
    assert per_cycle < MAX_GROWTH_PER_CYCLE_KB
    assert proc.exitcode == 0
