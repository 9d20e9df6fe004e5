"""Reliability and security (issue 7): malformed configurations, divergence, faults and hangs inside FMUs
(watchdog), determinism, crafted archives through the real loaders, FMU integrity."""
from __future__ import annotations

import json
import math
import multiprocessing
import os
import re
import shutil
import tempfile
import time
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

from auvcosim.orchestrator.auv.auv_system import auv_system
from auvcosim.orchestrator.cli import main
from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
from auvcosim.orchestrator.auv.mission import MissionConfig
from auvcosim.orchestrator.cosim.errors import ArchiveError, ConfigurationError, StepTimeoutError
from auvcosim.orchestrator.cosim.integrity import check_fmu_integrity, require_integrity
from auvcosim.orchestrator.cosim.master import Component, Connection, CoSimulation, Experiment, System
from auvcosim.orchestrator.cosim.system import RunStatus
from auvcosim.orchestrator.auv.runner import run_scenario
from auvcosim.orchestrator.auv.scenario import parse_scenario
from auvcosim.orchestrator.cosim.ssp import export_ssp, load_ssp
from auvcosim.orchestrator.cosim.watchdog import WatchdogConfig, run_watched
from fault_relay import fault_system
from file_helpers import rezip, write


# =============================================================================================
# 1. Malformed scenarios, SSPs, missing and inconsistent FMUs: one message with every problem,
#    non-zero exit through the CLI
# =============================================================================================

BAD_SCENARIOS = {
    "unknown keys": ('colour = "red"\n[controller]\nlaw = "asb"\ngain = 3\n[warp]\nfactor = 9\n',
                     ["colour", "gain", "warp"]),
    "wrong types": ('[controller]\nadaptive = "yes"\nGamma = "lots"\n[noise]\nseed = 1.5\n[run]\nduration = "long"\n',
                    ["adaptive", "Gamma = 'lots'", "seed = 1.5", "duration = 'long'"]),
    "no way-points": ("[guidance]\nwaypoints = []\n", ["waypoints"]),
    "one way-point": ("[guidance]\nwaypoints = [[0, 0]]\n", ["waypoints has 1 row"]),
    "way-points not pairs": ("[guidance]\nwaypoints = [[0, 0, 0], [1]]\n", ["waypoints"]),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENARIOS))
def test_malformed_scenario_exits_nonzero_listing_every_problem(tmp_path, capsys, case):
    text, needles = BAD_SCENARIOS[case]
    path = write(tmp_path / "bad.toml", text)
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("auv-cosim: error: invalid scenario")
    for needle in needles:
        assert needle in err, (needle, err)
    assert not (tmp_path / "out").exists()          # nothing ran
    if len(needles) > 1:
        assert f"{len(needles)} problems" in err or "problems" in err


def test_all_scenario_problems_at_once(tmp_path, capsys):
    text = ('colour = "red"\n[controller]\nlaw = "pid"\ngain = 3\nadaptive = "yes"\nGamma = "lots"\n[warp]\n'
            'factor = 9\n[noise]\nseed = 1.5\n[run]\nduration = "long"\n[guidance]\nwaypoints = [[0, 0]]\nrho0 = "far"\n')
    with pytest.raises(ConfigurationError) as info:
        parse_scenario(tomllib.loads(text))
    assert len(info.value.problems) >= 8
    assert main(["run", str(write(tmp_path / "all.toml", text))]) == 2
    err = capsys.readouterr().err
    assert f"{len(info.value.problems)} problems" in err
    assert main(["run", str(tmp_path / "missing.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.fixture(scope="module")
def short_ssp(built_fmus, tmp_path_factory):
    path = tmp_path_factory.mktemp("ssp") / "auv.ssp"
    return export_ssp(auv_system(MissionConfig(duration=10.0), built_fmus), Experiment(stop_time=10.0), path)


def _ssd_edit(*pairs):
    def edit(name, data):
        if name != "SystemStructure.ssd":
            return data
        text = data.decode()
        for old, new in pairs:
            assert old in text, old
            text = text.replace(old, new, 1)
        return text.encode()
    return edit


SSD_FAULTS = {
    # name: (edits of SystemStructure.ssd, entries dropped, expected text)
    "missing component source": ((), ("resources/observer.fmu",), "observer.fmu' does not exist"),
    "dangling connection": (('endElement="plant" endConnector="tau_X"', 'endElement="ghost" endConnector="tau_X"'),
                            (), "end component 'ghost' does not exist"),
    "type mismatch": (('startElement="guidance" startConnector="psi_d"', 'startElement="guidance" startConnector="wp_index"'),
                      (), "type Integer does not match Real"),
    "causality mismatch": (('endElement="controller" endConnector="psi_m"', 'endElement="controller" endConnector="tau_N"'),
                           (), "controller.tau_N has causality 'output', expected 'input'"),
    "order does not cover the FMUs": (('order="plant sensors observer guidance controller"', 'order="plant sensors"'),
                                      (), "does not cover components ['observer', 'guidance', 'controller']"),
}


@pytest.mark.parametrize("case", sorted(SSD_FAULTS))
def test_malformed_ssp_is_reported_and_validate_exits_nonzero(short_ssp, tmp_path, capsys, case):
    edits, drop, needle = SSD_FAULTS[case]
    bad = rezip(short_ssp, tmp_path / "bad.ssp", _ssd_edit(edits) if edits else None, drop)
    with pytest.raises(ConfigurationError) as info:
        load_ssp(bad, tmp_path / "x")
    assert any(needle in p for p in info.value.problems), info.value.problems
    assert main(["validate", str(bad)]) == 2
    assert needle in capsys.readouterr().err


def test_every_ssp_problem_in_one_message(short_ssp, tmp_path, capsys):
    edits = [e for e, _, _ in SSD_FAULTS.values() if e]
    bad = rezip(short_ssp, tmp_path / "bad.ssp", _ssd_edit(*edits), ("resources/observer.fmu",))
    with pytest.raises(ConfigurationError) as info:
        load_ssp(bad, tmp_path / "x")
    text = str(info.value)
    for _, _, needle in SSD_FAULTS.values():
        assert needle in text, needle
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{len(info.value.problems)} problems" in err and len(info.value.problems) >= 5


def test_missing_fmu_file(built_fmus, tmp_path, capsys):
    assert main(["validate", str(tmp_path / "nowhere.fmu")]) == 2
    assert "does not exist" in capsys.readouterr().err
    system = auv_system(MissionConfig(duration=5.0), built_fmus).replace_component("sensors", str(tmp_path / "gone.fmu"))
    for run in (lambda: CoSimulation(system).run(Experiment(stop_time=1.0)),
                lambda: run_watched(system, Experiment(stop_time=1.0), 5.0)):
        with pytest.raises(ConfigurationError, match="gone.fmu' does not exist"):
            run()
    assert check_fmu_integrity(tmp_path / "gone.fmu") == [f"gone.fmu: FMU {str(tmp_path / 'gone.fmu')!r} does not exist"]


# -- integrity: an FMU whose GUID does not match its content ------------------------------------

def _tampered(built_fmus, tmp_path) -> dict:
    plant = built_fmus["plant"]
    with zipfile.ZipFile(plant) as zf:
        guid = re.search(rb'guid="([^"]+)"', zf.read("modelDescription.xml")).group(1).decode()
        module = zf.read("resources/slavemodule.txt").decode().strip()
    with zipfile.ZipFile(built_fmus["controller"]) as zf:
        controller_md = zf.read("modelDescription.xml")
    other = "0" * 8 + guid[8:]
    return {
        "edited guid": (rezip(plant, tmp_path / "guid.fmu", lambda n, d: d.replace(guid.encode(), other.encode())
                               if n == "modelDescription.xml" else d),
                        [f"modelDescription guid {other!r} does not match the build record's guid {guid!r}"]),
        "other build's modelDescription": (
            rezip(plant, tmp_path / "swap.fmu", lambda n, d: controller_md if n == "modelDescription.xml" else d),
            ["does not match the build record's guid", "modelIdentifier 'AuvController' does not match",
             "no binary binaries/linux64/AuvController.so"]),
        "edited build record": (
            rezip(plant, tmp_path / "record.fmu", lambda n, d: d.replace(guid.encode(), other.encode())
                   if n.endswith("auvcosim_build.json") else d),
            ["does not match the build record's guid", "is not the guid of its source hash"]),
        "another module runs": (
            rezip(plant, tmp_path / "module.fmu", lambda n, d: b"fmu_plant_000000000000\n" if n.endswith("slavemodule.txt")
                   else d, add={"resources/fmu_plant_000000000000.py": b"raise SystemExit\n"}),
            ["names 'fmu_plant_000000000000', the build record " + repr(module)]),
        "binary removed": (rezip(plant, tmp_path / "nobin.fmu", drop=("binaries/linux64/AuvPlant.so",)),
                           ["no binary binaries/linux64/AuvPlant.so"]),
    }


def test_integrity_of_the_built_fmus(built_fmus, tmp_path):
    for name, path in built_fmus.items():
        assert check_fmu_integrity(path) == [], name
    require_integrity(built_fmus)   # does not raise


def test_integrity_detects_a_guid_that_does_not_match_the_content(built_fmus, tmp_path):
    cases = _tampered(built_fmus, tmp_path)
    for case, (path, needles) in cases.items():
        problems = check_fmu_integrity(path)
        for needle in needles:
            assert any(needle in p for p in problems), (case, needle, problems)
    with pytest.raises(ConfigurationError) as info:
        require_integrity({case: path for case, (path, _) in cases.items()})
    assert len(info.value.problems) >= len(cases)
    assert all(p.startswith("component ") for p in info.value.problems)


def test_validate_and_load_ssp_refuse_an_inconsistent_fmu(built_fmus, short_ssp, tmp_path, capsys):
    path, needles = _tampered(built_fmus, tmp_path)["edited guid"]
    assert main(["validate", str(path)]) != 0
    assert needles[0] in capsys.readouterr().err
    bad_ssp = rezip(short_ssp, tmp_path / "bad.ssp", lambda n, d: path.read_bytes() if n == "resources/plant.fmu" else d)
    with pytest.raises(ConfigurationError, match="does not match the build record"):
        load_ssp(bad_ssp, tmp_path / "x")


# =============================================================================================
# 2. Divergence: ASB drift stops at a bound on theta^6, naming variable, FMU and time; results kept
# =============================================================================================

def test_asb_drift_stops_at_the_theta_bound_and_keeps_the_results(built_fmus, tmp_path):
    table = {"controller": {"law": "asb"}, "noise": {"enabled": True, "seed": 3}, "run": {"duration": 400.0}}
    ref = run_closed_loop(parse_scenario(table).mission)       # in-process: the same bits as the co-simulation
    theta6 = ref["theta_hat6"]
    bound = float(theta6[0]) + 2.0                              # theta^6 = -N_r drifts upwards under noise
    k = int(np.argmax(np.abs(theta6) > bound))
    assert 0 < k < len(theta6) - 1
    table["run"]["bounds"] = {"controller.theta_hat[6]": bound}
    out = run_scenario(parse_scenario(table), tmp_path / "out", built_fmus["plant"].parent, plots=False)
    res = out.result
    assert res.status == "diverged"
    err = res.error
    assert (err.instance, err.variable, err.bound) == ("controller", "theta_hat[6]", bound)
    assert err.time == pytest.approx(ref["t"][k]) and err.value == theta6[k]
    assert f"controller.theta_hat[6] = {float(theta6[k])!r} exceeds its bound" in str(err)
    assert f"at t = {ref['t'][k]:g} s" in str(err)
    # everything up to and including the offending row is written
    meta = json.loads((tmp_path / "out" / "indices.json").read_text())
    assert meta["status"] == "diverged" and meta["samples"] == k and "theta_hat[6]" in meta["error"]
    rows = np.genfromtxt(tmp_path / "out" / "results.csv", delimiter=",", skip_header=1)
    header = (tmp_path / "out" / "results.csv").read_text().splitlines()[0].split(",")
    col = header.index('"controller.theta_hat[6]"')
    assert rows.shape[0] == k + 1
    np.testing.assert_array_equal(rows[:, col], theta6[:k + 1])
    np.testing.assert_array_equal(rows[:, 0], ref["t"][:k + 1])


# =============================================================================================
# 3. Faults inside FMUs, including a hang, through the watchdog
# =============================================================================================

EXP = Experiment(stop_time=10.0, record=(("plant", "x"), ("plant", "psi"), ("controller", "tau_N"), ("fault", "out3")))


def _watch_dirs():
    return set(Path(tempfile.gettempdir()).glob("auvcosim-watch-*"))


@pytest.fixture
def private_tmpdir(tmp_path, monkeypatch):
    """This test's own temporary folder ($TMPDIR and tempfile's): other runs on the machine make
    auvcosim-* folders in the shared one meanwhile."""
    folder = tmp_path / "tmpdir"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    monkeypatch.setenv("TMPDIR", str(folder))
    return folder


def test_hang_is_killed_after_the_step_timeout_and_partial_results_are_kept(built_fmus, fault_fmu, private_tmpdir):
    clean = CoSimulation(fault_system(built_fmus, fault_fmu, 0)).run(EXP)
    assert clean.status == "ok"
    before = _watch_dirs()
    t0 = time.monotonic()
    res = run_watched(fault_system(built_fmus, fault_fmu, 4, hang_seconds=600.0), EXP,
                      WatchdogConfig(step_timeout=1.0))
    wall = time.monotonic() - t0
    assert res.status is RunStatus.TIMEOUT and res.status == "timeout"   # an enum member, written as its value
    err = res.error
    assert isinstance(err, StepTimeoutError)
    assert (err.instance, err.function, err.timeout) == ("fault", "fmi2DoStep", 1.0)
    assert err.time == 4.5                      # the step [4.5, 5.0] reaches fault_time
    assert "FMU 'fault': fmi2DoStep at t = 4.5 s did not return within the step timeout of 1 s" in str(err)
    # rows 0..9 (t = 0 .. 4.5) were streamed before the hang: the values of the clean run
    assert len(res.time) == 10 and res.names == clean.names
    np.testing.assert_array_equal(res.time, clean.time[:10])
    np.testing.assert_array_equal(res.values, clean.values[:10])
    # nothing is left running, nothing left on disk
    assert res.child_exitcode == -9
    assert multiprocessing.active_children() == []
    with pytest.raises(ProcessLookupError):
        os.kill(res.child_pid, 0)
    assert _watch_dirs() <= before
    assert wall < 30.0
    print(f"\nhang: killed after {wall:.2f} s wall (step timeout 1 s, hang 600 s), {len(res.time)} rows kept")


@pytest.mark.parametrize("fault,status,needle", [
    (0, "ok", None),
    (1, "discarded", "returned discard"),
    (2, "error", "returned fatal"),
    (3, "diverged", "= nan is not finite"),
], ids=["none", "discard", "exception", "nan"])
def test_faults_through_the_watchdog_equal_the_in_process_run(built_fmus, fault_fmu, fault, status, needle):
    system = fault_system(built_fmus, fault_fmu, fault)
    ref = CoSimulation(system).run(EXP)
    res = run_watched(system, EXP, 5.0)
    assert ref.status == res.status == status
    assert type(res.error) is type(ref.error) and str(res.error) == str(ref.error)
    if needle:
        assert needle in str(res.error) and res.error.instance == "fault" and res.error.time == ref.error.time
    assert res.names == ref.names and res.abandoned == ref.abandoned
    np.testing.assert_array_equal(res.time, ref.time)
    np.testing.assert_array_equal(res.values, ref.values)
    assert multiprocessing.active_children() == []


def test_watchdog_configuration_is_checked():
    with pytest.raises(ConfigurationError) as info:
        WatchdogConfig(step_timeout=0.0, start_timeout=math.nan)
    assert len(info.value.problems) == 2 and "step_timeout = 0.0 s" in str(info.value)


# =============================================================================================
# 4. Determinism
# =============================================================================================

def test_cli_runs_are_byte_identical(built_fmus, tmp_path, monkeypatch):
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(built_fmus["plant"].parent))
    scen = write(tmp_path / "s.toml", '[controller]\nlaw = "asb"\n[noise]\nenabled = true\nseed = 5\n'
                                       'position = 1.0\n[observer]\nuse = true\nmethod = "kalman"\n[run]\nduration = 30\n')
    outs = []
    for i in range(2):
        assert main(["run", str(scen), "--out", str(tmp_path / f"o{i}")]) == 0
        outs.append(tmp_path / f"o{i}")
    a, b = ((o / "results.csv").read_bytes() for o in outs)
    assert a == b and len(a.splitlines()) == 62
    ja, jb = (json.loads((o / "indices.json").read_text()) for o in outs)
    ja.pop("wall_time_s"), jb.pop("wall_time_s")
    assert ja == jb


class _Driver:
    """A Gauss-Seidel loop over the FMUs of a System, written with fmpy directly so the test can
    save and restore the FMU states mid-run (the master does what this does; checked below)."""

    def __init__(self, system: System, root: Path):
        import fmpy
        from fmpy.fmi2 import FMU2Slave

        self.system, self.slaves, self.vars = system, {}, {}
        for c in system.components:
            unzip = fmpy.extract(c.fmu, unzipdir=str(root / c.name))
            md = fmpy.read_model_description(unzip)
            self.vars[c.name] = {v.name: v for v in md.modelVariables}
            s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=c.name)
            s.instantiate(loggingOn=False)
            self.slaves[c.name] = s
        self.latest = {}
        self.record = [(c.name, v.name) for c in system.components for v in self.vars[c.name].values()
                       if v.causality == "output" and v.type == "Real"]

    def _set(self, name, var_name, value):
        v = self.vars[name][var_name]
        s = self.slaves[name]
        {"Real": s.setReal, "Integer": s.setInteger, "Boolean": s.setBoolean}[v.type](
            [v.valueReference], [{"Real": float, "Integer": int, "Boolean": bool}[v.type](value)])

    def _get(self, name, var_name):
        v = self.vars[name][var_name]
        s = self.slaves[name]
        return {"Real": s.getReal, "Integer": s.getInteger, "Boolean": s.getBoolean}[v.type]([v.valueReference])[0]

    def apply(self, name):
        for c in self.system.connections:
            if c.end[0] == name and c.start in self.latest:
                self._set(name, c.end[1], self.latest[c.start])

    def refresh(self, name):
        for c in self.system.connections:
            if c.start[0] == name:
                self.latest[c.start] = self._get(*c.start)

    def row(self):
        return [self._get(a, b) for a, b in self.record]

    def initialise(self):
        order = self.system.order
        for name in order:
            self.slaves[name].setupExperiment(startTime=0.0)
            for p, val in self.system.component(name).parameters.items():
                self._set(name, p, val)
            self.slaves[name].enterInitializationMode()
        for name in order:
            self.apply(name)
            self.slaves[name].exitInitializationMode()
            self.refresh(name)
        for name in order:
            self.apply(name)
        return self.row()

    def step(self, t, h=0.5):
        for name in self.system.order:
            self.apply(name)
            self.slaves[name].doStep(t, h)
            self.refresh(name)
        return self.row()

    def free(self):
        for s in self.slaves.values():
            s.terminate()
            s.freeInstance()


def test_save_restore_of_all_five_fmus_mid_run_reproduces_the_rows(built_fmus, tmp_path):
    """Run to t1, getFMUstate on all five, continue to t2; setFMUstate back, continue again: the same
    bits. Noise, the Kalman observer in the loop and ASB adaptation make every state matter."""
    cfg = parse_scenario({"controller": {"law": "asb"}, "noise": {"enabled": True, "seed": 9, "position": 1.0},
                          "observer": {"use": True, "method": "kalman"}}).mission
    system = auv_system(cfg, built_fmus)
    k1, k2 = 30, 60
    drv = _Driver(system, tmp_path)
    try:
        rows = [drv.initialise()] + [drv.step(k * 0.5) for k in range(k1)]
        states = {n: s.getFMUstate() for n, s in drv.slaves.items()}
        first = [drv.step(k * 0.5) for k in range(k1, k2)]
        for n, s in drv.slaves.items():
            s.setFMUstate(states[n])
        for n in system.order:
            drv.refresh(n)
        again = [drv.step(k * 0.5) for k in range(k1, k2)]
        for n, s in drv.slaves.items():
            s.freeFMUstate(states[n])
    finally:
        drv.free()
    assert np.array(first).tobytes() == np.array(again).tobytes()
    assert np.array(first)[-1].tolist() != np.array(rows)[-1].tolist()     # it did move on
    # the driver is the master's Gauss-Seidel loop, bit for bit
    res = CoSimulation(system).run(Experiment(stop_time=k2 * 0.5, record=tuple(drv.record)))
    assert res.status == "ok"
    assert np.array(rows + first).tobytes() == res.values.tobytes()


# =============================================================================================
# 6. Crafted archives through the real loaders: nothing is written outside the extraction folder
# =============================================================================================

def _tree(root: Path) -> set:
    return {p.relative_to(root).as_posix() for p in root.rglob("*")}


@pytest.fixture
def sandbox(tmp_path):
    """A folder whose complete content is compared before and after; returns (folder, snapshot)."""
    box = tmp_path / "box"
    box.mkdir()
    (box / "keep.txt").write_text("untouched")
    return box


def test_crafted_fmu_with_dotdot_entries_through_cosimulation(built_fmus, sandbox, private_tmpdir):
    bad = rezip(built_fmus["sensors"], sandbox / "evil.fmu",
                 add={"../../evil.txt": b"pwned", "resources/../../../evil2.txt": b"pwned"})
    before = _tree(sandbox)
    def run_folders():                       # (the shared extraction cache is made on first use: not counted)
        return {p for p in Path(tempfile.gettempdir()).glob("auvcosim-*") if "fmu-cache" not in p.name}

    tmp_before = run_folders()
    system = auv_system(MissionConfig(duration=2.0), built_fmus).replace_component("sensors", str(bad))
    with pytest.raises(ArchiveError, match=r"contains '\.\.'"):
        CoSimulation(system).run(Experiment(stop_time=1.0))
    with pytest.raises(ArchiveError, match=r"contains '\.\.'"):
        CoSimulation(system, workdir=str(sandbox / "work")).run(Experiment(stop_time=1.0))
    assert all(p.startswith("work") for p in _tree(sandbox) - before)   # only inside the extraction folder
    assert not list(sandbox.parent.parent.rglob("evil*.txt"))
    for p in (sandbox.parent / "evil.txt", sandbox.parent.parent / "evil.txt", sandbox.parent / "evil2.txt"):
        assert not p.exists()
    assert run_folders() == tmp_before                                  # the temporary folder was removed


def test_ssp_with_a_symlink_entry_through_load_ssp(short_ssp, sandbox):
    info = zipfile.ZipInfo("resources/link.fmu")
    info.external_attr = (0o120777) << 16                 # S_IFLNK: a symbolic link to /etc/passwd
    bad = shutil.copy(short_ssp, sandbox / "link.ssp")
    with zipfile.ZipFile(bad, "a") as zf:
        zf.writestr(info, "/etc/passwd")
    before = _tree(sandbox)
    dest = sandbox / "x"
    with pytest.raises(ArchiveError, match="symbolic link"):
        load_ssp(bad, dest)
    assert not dest.exists() and _tree(sandbox) == before
    assert main(["validate", str(bad)]) == 2


def test_zip_bomb_ssp_through_load_ssp(short_ssp, sandbox):
    bad = shutil.copy(short_ssp, sandbox / "bomb.ssp")
    with zipfile.ZipFile(bad, "a", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("resources/bomb.bin", b"\0" * (64 << 20))          # 64 MiB -> ~64 KiB compressed
    assert bad.stat().st_size < short_ssp.stat().st_size + (1 << 20)
    before = _tree(sandbox)
    with pytest.raises(ArchiveError, match="expands"):
        load_ssp(bad, sandbox / "x")
    assert _tree(sandbox) == before


def _report_pythonfmu(conn):
    """Spawned child: where ``import pythonfmu`` comes from with the sys.path it inherited."""
    import pythonfmu

    conn.send(pythonfmu.__file__)
    conn.close()


def test_an_fmus_resources_folder_shadows_nothing_here_or_in_spawned_children(built_fmus, fault_fmu, monkeypatch):
    """pythonfmu puts an instantiated FMU's resources folder at the front of sys.path; the fault relay
    (a plain pythonfmu FMU) ships a pythonfmu copy there. The master moves such folders to the end."""
    import sys

    import pythonfmu

    # start from a sys.path without FMU folders (other tests instantiate FMUs through fmpy directly)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if not (Path(p) / "slavemodule.txt").is_file()])
    assert CoSimulation(fault_system(built_fmus, fault_fmu, 0)).run(EXP).status == "ok"
    is_fmu = [(Path(p) / "slavemodule.txt").is_file() for p in sys.path]
    assert any(is_fmu)                                       # pythonfmu left them on sys.path...
    assert is_fmu == sorted(is_fmu)                          # ...but behind every other entry
    ctx = multiprocessing.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_report_pythonfmu, args=(send,))
    child.start()
    send.close()
    assert recv.poll(60) and recv.recv() == pythonfmu.__file__
    child.join(30)


@pytest.mark.parametrize("fmi", [2, 3])
def test_building_with_an_fmus_pythonfmu_copy_is_refused(tmp_path, monkeypatch, fmi):
    from dataclasses import replace

    from auvcosim.fmus import build

    copy = tmp_path / build.STANDARDS[fmi].package
    copy.mkdir()
    (copy / "__init__.py").write_text("")
    monkeypatch.setitem(build.STANDARDS, fmi, replace(build.STANDARDS[fmi], directory=copy))
    with pytest.raises(build.BuildError, match="has no builder binaries"):
        build.source_hash(build.FMUS_ROOT / "plant", fmi=fmi)
