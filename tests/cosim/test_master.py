"""The generic master driving the five AUV FMUs: equality with the in-process loop, algorithms,
faults, interface checks, SSP round trip and foreign hosts (libcosim, fmpy.simulate_ssp)."""
import json
import math
import zipfile

import numpy as np
import pytest

from auvcosim.models import sensors as sn
from auvcosim.orchestrator.auv.auv_system import auv_system, run_cosim
from auvcosim.orchestrator.auv.layout import SIGNALS, SIGNAL_MAP
from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
from auvcosim.orchestrator.auv.mission import ControllerCase, MissionConfig
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.master import (Algorithm, Component, Connection, CoSimulation, Experiment, System,
                                          causal_order)

SHORT = MissionConfig(duration=60.0)


def _rel_err(a, b):
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(a), 1.0)))


@pytest.mark.parametrize("noise", [False, True], ids=["no-noise", "noise"])
@pytest.mark.parametrize("case", list(ControllerCase), ids=lambda c: c.name.lower())
def test_gauss_seidel_cosim_equals_in_process_loop(built_fmus, case, noise):
    cfg = SHORT.with_case(case, sensors=sn.SensorConfig(seed=11) if noise else sn.NO_NOISE)
    ref = run_closed_loop(cfg)
    got, raw = run_cosim(cfg, built_fmus)
    assert raw.status == "ok", raw.error
    for name in SIGNALS:
        assert _rel_err(ref[name], got[name]) <= 1e-9, name
        np.testing.assert_array_equal(ref[name], got[name], err_msg=name)  # in fact bit-identical


def test_full_mission_with_observer_in_the_loop_equals_in_process(built_fmus):
    cfg = MissionConfig(sensors=sn.SensorConfig(bound_x=1.0, bound_y=1.0, seed=2), observer="kalman",
                        use_observer=True).with_case(ControllerCase.DCAL_ADAPTIVE)
    ref = run_closed_loop(cfg)
    got, raw = run_cosim(cfg, built_fmus)
    assert raw.status == "ok"
    for name in SIGNALS:
        np.testing.assert_array_equal(ref[name], got[name], err_msg=name)
    assert got.indices == ref.indices


def test_jacobi_adds_one_step_per_hop(built_fmus):
    """Jacobi: sensors see the plant's outputs of the previous point, so (noise off) the
    measurement at t_k is the truth at t_{k-1}; Gauss-Seidel samples the truth at t_k."""
    cfg = SHORT.with_case(ControllerCase.DCAL_PERFECT)
    gs, _ = run_cosim(cfg, built_fmus, Algorithm.GAUSS_SEIDEL)
    ja, raw = run_cosim(cfg, built_fmus, Algorithm.JACOBI)
    assert raw.status == "ok"
    np.testing.assert_array_equal(gs["psi_m"], gs["psi"])
    np.testing.assert_array_equal(ja["psi_m"][1:], ja["psi"][:-1])
    assert ja.indices["J_uv"] > gs.indices["J_uv"]   # the extra loop delay costs tracking


def test_causal_order_is_derived_from_the_graph(built_fmus):
    system = auv_system(SHORT, built_fmus)
    unordered = System(tuple(reversed(system.components)), system.connections, None)
    feed = {"plant": False, "sensors": True, "observer": False, "guidance": True, "controller": True}
    order = causal_order(unordered, feed)
    assert order.index("plant") < order.index("sensors") < order.index("controller")
    assert order.index("sensors") < order.index("guidance")


def test_interface_mismatch_reported_before_the_run_all_at_once(built_fmus, tmp_path):
    system = auv_system(SHORT, built_fmus).replace_component("controller", str(built_fmus["guidance"]), {})
    with pytest.raises(ConfigurationError) as info:
        CoSimulation(system).run(Experiment(stop_time=1.0))
    problems = info.value.problems
    assert any("controller has no variable 'tau_X'" in p for p in problems)
    assert any("has causality 'output', expected 'input'" in p for p in problems)  # guidance.psi_d is an output
    assert len(problems) >= 10


def test_configuration_problems_listed_together(built_fmus, tmp_path):
    comps = (Component("a", str(built_fmus["plant"])), Component("a", str(tmp_path / "missing.fmu")))
    conns = (Connection(("a", "x"), ("ghost", "x")),)
    with pytest.raises(ConfigurationError) as info:
        CoSimulation(System(comps, conns, ("a", "b"))).run(Experiment(stop_time=1.0))
    text = str(info.value)
    for needle in ("duplicate component names", "does not exist", "'ghost' does not exist", "unknown components"):
        assert needle in text
    with pytest.raises(ConfigurationError, match="step_size"):
        Experiment(stop_time=1.0, step_size=0.0)


def _with_fault(built_fmus, fault_fmu, fault, where):
    """The AUV system with the fault relay inserted on the controller -> plant (where='last') or
    plant -> sensors (where='first') connections."""
    base = auv_system(MissionConfig(duration=20.0), built_fmus)
    if where == "last":
        names = [f"tau_{a}" for a in "XYN"]
        src, dst = "controller", "plant"
        order = base.order + ("fault",)
    else:
        names = ["x", "y", "psi"]
        src, dst = "plant", "sensors"
        order = ("plant", "fault") + base.order[1:]
    conns = [c for c in base.connections if not (c.start[0] == src and c.end[0] == dst and c.end[1] in names)]
    conns += [Connection((src, n), ("fault", f"in{i}")) for i, n in enumerate(names, 1)]
    conns += [Connection(("fault", f"out{i}"), (dst, n)) for i, n in enumerate(names, 1)]
    comp = Component("fault", str(fault_fmu), {"fault": fault, "fault_time": 5.0, "hang_seconds": 0.01})
    return System(base.components + (comp,), tuple(conns), order)


@pytest.mark.parametrize("where", ["first", "last"])
@pytest.mark.parametrize("fault,status,needle", [
    (1, "discarded", "returned discard"),
    (2, "error", "returned fatal"),
    (3, "diverged", "fault.out1 = nan is not finite"),
], ids=["discard", "exception", "nan"])
def test_faults_stop_cleanly_with_a_report_and_partial_results(built_fmus, fault_fmu, fault, status, needle, where):
    res = CoSimulation(_with_fault(built_fmus, fault_fmu, fault, where)).run(Experiment(stop_time=20.0))
    assert res.status == status
    assert needle in str(res.error)
    assert res.error.time == pytest.approx(4.5 if fault != 3 else 5.0)
    assert res.error.instance == "fault"
    assert len(res.time) in (10, 11)       # everything up to the failure is kept
    assert np.all(np.isfinite(res["plant.x"][:-1]))
    if fault == 2:
        assert res.abandoned == ["fault"] and "fault injected: exception" in str(res.error)
    else:
        assert res.abandoned == []


def test_fmu_rejecting_an_input_names_it(built_fmus):
    """A real FMU refusing a NaN input: discard at the next step, with its own message."""
    system = auv_system(SHORT, built_fmus)
    comps = tuple(Component(c.name, c.fmu, dict(c.parameters, tau_X=math.nan) if c.name == "plant" else c.parameters)
                  for c in system.components)
    conns = tuple(c for c in system.connections if c.end != ("plant", "tau_X"))
    res = CoSimulation(System(comps, conns, system.order)).run(Experiment(stop_time=10.0))
    assert res.status == "discarded"
    assert "tau_X = nan is not finite" in str(res.error)
    assert res.error.instance == "plant"


def test_divergence_bound_stops_the_run(built_fmus):
    cfg = SHORT.with_case(ControllerCase.ASB_ADAPTIVE)
    got, raw = run_cosim(cfg, built_fmus, bounds={("plant", "x"): 10.0})
    assert raw.status == "diverged"
    assert "plant.x" in str(raw.error) and "exceeds its bound" in str(raw.error)
    assert raw["plant.x"][-1] > 10.0 and np.all(raw["plant.x"][:-1] <= 10.0)


def test_realtime_mode_paces_and_reports(built_fmus):
    cfg = MissionConfig(duration=10.0)
    got, raw = run_cosim(cfg, built_fmus, realtime_factor=50.0)
    assert raw.status == "ok"
    assert raw.wall_time >= 10.0 / 50.0
    rt = raw.realtime
    assert rt.factor == 50.0 and rt.deadline_misses >= 0 and rt.step_time_mean == pytest.approx(0.01, rel=0.5)


def test_cross_check_csv(built_fmus, tmp_path):
    got, raw = run_cosim(MissionConfig(duration=5.0), built_fmus)
    path = raw.write_csv(tmp_path / "r.csv")
    lines = path.read_text().splitlines()
    assert lines[0].startswith('"time","plant.x"')
    assert len(lines) == 12   # header + t = 0, 0.5, ..., 5
    back = np.genfromtxt(path, delimiter=",", skip_header=1)
    np.testing.assert_array_equal(back[:, 0], raw.time)
    np.testing.assert_array_equal(back[:, 1:], raw.values)


def test_modification_without_theta_bar_defaults_to_theta0_in_both_paths(built_fmus):
    """sigma-modification without theta_bar: in-process loop and controller FMU both pull towards theta^(0)."""
    from dataclasses import replace

    from auvcosim.models import controllers as ctl

    cfg = replace(MissionConfig(duration=30.0, sensors=sn.PAPER_NOISE),
                  controller=ctl.ControllerConfig(law="asb", modification="sigma", mod_gain=1e-4))
    ref = run_closed_loop(cfg)
    got, raw = run_cosim(cfg, built_fmus)
    assert raw.status == "ok"
    for name in SIGNALS:
        np.testing.assert_array_equal(ref[name], got[name], err_msg=name)


def test_model_descriptions_are_parsed_once_per_file_version(built_fmus, tmp_path):
    import os

    from auvcosim.orchestrator.cosim.master import read_interface

    folder = tmp_path / "plant"
    with zipfile.ZipFile(built_fmus["plant"]) as z:
        z.extractall(folder)
    md1, vars1 = read_interface(None, folder)
    assert read_interface(None, folder)[0] is md1            # same file version: the parsed object again
    xml = folder / "modelDescription.xml"
    text = xml.read_text()
    xml.write_text(text.replace('generationTool="', 'generationTool="changed: ', 1))
    st = xml.stat()
    os.utime(xml, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    md2, vars2 = read_interface(None, folder)
    assert md2 is not md1 and md2.generationTool.startswith("changed: ")
    assert vars2.keys() == vars1.keys()


def test_bounds_that_cannot_be_checked_are_configuration_errors(built_fmus):
    with pytest.raises(ConfigurationError) as info:
        Experiment(stop_time=1.0, bounds={("plant", "u"): math.nan, ("plant", "v"): -1.0, "plant.r": 1.0})
    text = str(info.value)
    assert "nan" in text and "-1.0" in text and "'plant.r'" in text
    system = auv_system(MissionConfig(duration=1.0), built_fmus)
    exp = Experiment(stop_time=1.0, record=(("plant", "u"),),
                     bounds={("plant", "nope"): 1.0, ("plant", "v"): 10.0, ("plant", "u"): 10.0})
    with pytest.raises(ConfigurationError) as info:
        CoSimulation(system).run(exp)
    text = str(info.value)
    assert "plant.nope: no such instance variable" in text and "plant.v: the variable is not recorded" in text
    assert "plant.u" not in text


def test_fmus_are_extracted_once_per_process_by_default_and_per_run_on_request(built_fmus, tmp_path, monkeypatch):
    import tempfile
    from pathlib import Path

    from auvcosim.orchestrator.cosim import extraction, master

    # this test's own temporary folder: other runs on the machine make auvcosim-* folders in the shared one
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    system = auv_system(MissionConfig(duration=1.0), built_fmus)
    exp = Experiment(stop_time=1.0, record=(("plant", "x"),))
    first = CoSimulation(system).run(exp)
    folders = dict(extraction.EXTRACTED._dirs)
    second = CoSimulation(system).run(exp)
    assert extraction.EXTRACTED._dirs == folders and len(folders) >= 5      # nothing extracted again
    assert all((f / "modelDescription.xml").is_file() and not f.name.endswith(".partial") for f in folders.values())
    assert np.array_equal(first.values, second.values)
    before = set(Path(tempfile.gettempdir()).glob("auvcosim-*"))
    with master.reuse_extractions(False):
        third = CoSimulation(system).run(exp)
    assert set(Path(tempfile.gettempdir()).glob("auvcosim-*")) == before   # the run's folder is gone
    assert np.array_equal(first.values, third.values)


def test_bounds_accept_numpy_numbers_and_refuse_huge_ones():
    Experiment(stop_time=1.0, bounds={("plant", "u"): np.float32(2.0), ("plant", "v"): np.int64(3)})
    with pytest.raises(ConfigurationError, match="is not a finite number >= 0"):
        Experiment(stop_time=1.0, bounds={("plant", "u"): 10 ** 400})


def test_cached_fmu_libraries_stay_loaded_and_the_process_exits_cleanly(built_fmus):
    """The libraries of cached extractions are kept loaded across runs (fmpy would unload and reload them
    every run); with several pythonfmu libraries loaded at exit the process must still exit with 0 (each
    kept library's interpreter guard is released before its static destructors run)."""
    import subprocess
    import sys

    code = (
        "import json, sys\n"
        "from auvcosim.orchestrator.auv.auv_system import auv_system\n"
        "from auvcosim.orchestrator.auv.mission import MissionConfig\n"
        "from auvcosim.orchestrator.cosim import fmi\n"
        "from auvcosim.orchestrator.cosim.master import CoSimulation, Experiment\n"
        "fmus = json.loads(sys.argv[1])\n"
        "system = auv_system(MissionConfig(duration=1.0), fmus)\n"
        "handles = []\n"
        "for _ in range(2):\n"
        "    sim = CoSimulation(system, on_slave=lambda s: handles.append(s.dll._handle))\n"
        "    assert sim.run(Experiment(stop_time=1.0, record=(('plant', 'x'),))).status == 'ok'\n"
        "print(handles[:5] == handles[5:], len(fmi._KEPT))\n")
    fmus = {k: str(v) for k, v in built_fmus.items()}
    proc = subprocess.run([sys.executable, "-c", code, json.dumps(fmus)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["True", "5"]
