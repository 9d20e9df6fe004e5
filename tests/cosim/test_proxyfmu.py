"""Blocks in their own proxyfmu processes and on a booter (cosim/proxyfmu.py, run --engine ecos, serve).

Lockstep results equal our Jacobi master bit for bit whether a block runs in ecos's process, in its own
process or through a booter on 127.0.0.1; the faults across the split (booter not reachable, port in
use, the booter or one remote process killed mid-run, an FMU that crashes or hangs in its own process)
each end the run with one message naming block, host and simulation time, keep the rows before it and
leave no proxyfmu process behind. Every booter here listens for a bounded time and is stopped by the test.
"""
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from auvcosim.orchestrator.auv.auv_system import auv_system
from auvcosim.orchestrator.auv.mission import MissionConfig
from auvcosim.orchestrator.auv.runner import scenario_experiment, scenario_system
from auvcosim.orchestrator.auv.scenario import load_scenario
from auvcosim.orchestrator.cli import main
from auvcosim.orchestrator.cosim import hosts
from auvcosim.orchestrator.cosim.errors import ConfigurationError, SimulationError
from auvcosim.orchestrator.cosim.master import Algorithm, CoSimulation, Component, Connection, Experiment, System
from auvcosim.orchestrator.cosim.proxyfmu import (BlockLost, BlockTimeout, Booter, Placement, port_in_use,
                                                  proxied_ssp, proxyfmu_program, run_ecos)
from fault_relay import fault_system

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "docs" / "examples" / "dcal_noise.toml"
CLI = [sys.executable, "-m", "auvcosim.orchestrator.cli"]


#: marks the proxyfmu processes of this test module (they inherit the environment): other runs on a shared
#: machine have theirs
TAG = f"AUVCOSIM_PROXYFMU_TEST={os.getpid()}"


@pytest.fixture(scope="module", autouse=True)
def _ecos():
    try:
        hosts.require("ecospy")
    except hosts.HostMissing as exc:
        pytest.skip(str(exc))
    name, value = TAG.split("=")
    old = os.environ.get(name)
    os.environ[name] = value
    yield
    if old is None:
        os.environ.pop(name, None)
    else:
        os.environ[name] = old
    assert _proxyfmu_processes() == [], "a proxyfmu process was left behind"


def _proxyfmu_processes() -> list:
    """The live proxyfmu processes (pgrep) started by this module's tests, zombies excluded."""
    out = subprocess.run(["pgrep", "-x", "proxyfmu"], capture_output=True, text=True).stdout.split()
    alive = []
    for pid in out:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            mine = TAG.encode() in Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if state != "Z" and mine:
            alive.append(pid)
    return alive


def _ours_before(pids_before) -> list:
    return [p for p in _proxyfmu_processes() if p not in pids_before]


def _free_port() -> int:
    """A port below 32768 (proxyfmu keeps ports as 16-bit signed integers) that is free now."""
    for _ in range(200):
        port = int.from_bytes(os.urandom(2), "little") % 20000 + 10000
        if not port_in_use(port):
            return port
    raise RuntimeError("no free port")


@pytest.fixture(scope="module")
def mission(built_fmus):
    """dcal_noise (nothing default) over 20 s, Jacobi, and our master's run of it."""
    sc = replace(load_scenario(EXAMPLE), bounds={}, algorithm=Algorithm.JACOBI)
    sc = replace(sc, mission=replace(sc.mission, duration=20.0))
    system = scenario_system(sc, built_fmus)
    exp = scenario_experiment(sc, system)
    return sc, system, exp, CoSimulation(system).run(exp)


def _same(res, ours, rows=None):
    rows = len(ours.time) if rows is None else rows
    assert res.names == ours.names
    np.testing.assert_array_equal(res.time, ours.time[:rows])
    np.testing.assert_array_equal(res.values, ours.values[:rows])


def test_placement_is_parsed_and_checked(mission):
    p = Placement.parse(False, ["controller=10.0.0.2:9000", "observer=target:9001"])
    assert p.where("controller") == "10.0.0.2:9000" and p.where("plant") == "in-process"
    assert p.source("controller", "resources/controller.fmu") == "proxyfmu://10.0.0.2:9000?file=resources/controller.fmu"
    assert Placement(isolate=True).source("plant", "x.fmu") == "proxyfmu://localhost?file=x.fmu"
    with pytest.raises(ConfigurationError) as info:
        Placement.parse(False, ["controller", "plant=host", "guidance=h:70000", "plant=h:1"])
    assert len(info.value.problems) == 4
    with pytest.raises(ConfigurationError, match="no block 'pilot'"):
        Placement.parse(False, ["pilot=h:1"]).check(mission[1])


def test_the_proxyfmu_program_is_cached_executable():
    exe = proxyfmu_program()
    assert os.access(exe, os.X_OK) and exe == proxyfmu_program()
    assert subprocess.run([str(exe), "-v"], capture_output=True, text=True, timeout=10).stdout.startswith("v")


def test_in_process_isolated_and_remote_blocks_equal_our_jacobi_master(mission, tmp_path):
    sc, system, exp, ours = mission
    before = _proxyfmu_processes()
    _same(run_ecos(system, exp, parameter_set=sc.name), ours)
    iso = run_ecos(system, exp, Placement(isolate=True), parameter_set=sc.name)
    assert iso.status == "ok" and set(iso.placement.values()) == {"isolated"}
    _same(iso, ours)
    port = _free_port()
    with Booter(port, tmp_path / "boot"):
        rem = run_ecos(system, exp, Placement.parse(False, [f"controller=127.0.0.1:{port}",
                                                            f"plant=127.0.0.1:{port}"]), parameter_set=sc.name)
    assert rem.status == "ok" and rem.placement["controller"] == f"127.0.0.1:{port}"
    _same(rem, ours)
    assert _ours_before(before) == []


def test_realtime_pacing_equals_lockstep_and_reports_its_deadlines(mission):
    sc, system, exp, ours = mission
    short = replace(exp, stop_time=10.0, realtime_factor=20.0)      # 20 steps in 0.5 s of wall clock
    res = run_ecos(system, short, parameter_set=sc.name)
    assert res.status == "ok"
    _same(res, ours, rows=21)
    rt = res.realtime
    assert rt.factor == 20.0 and rt.deadline_misses >= 0 and rt.step_time_mean > 0 and rt.step_time_max >= rt.step_time_mean
    # paced against absolute deadlines: a step never ends before the deadline of the step before it
    # (step k is due at start + k * 0.025 s), so the 20 step intervals add up to at least 19 periods
    assert 20 * rt.step_time_mean >= 19 * 0.5 / 20.0
    assert rt.deadline_misses == 0 or rt.max_lateness > 0


def test_both_engines_record_the_realtime_figures_in_indices_json(mission, tmp_path, built_fmus):
    import json

    from auvcosim.orchestrator.auv.runner import run_scenario

    sc = replace(mission[0], mission=replace(mission[0].mission, duration=5.0))
    for name, ecos in (("ours", None), ("ecos", Placement())):
        run_scenario(sc, tmp_path / name, built_fmus["plant"].parent, plots=False, ecos=ecos, realtime_factor=50.0)
        meta = json.loads((tmp_path / name / "indices.json").read_text())
        rt = meta["realtime"]
        assert rt["factor"] == 50.0 and rt["deadline_misses"] >= 0 and rt["step_time_mean_s"] > 0, name
        assert ("engine" in meta) == (ecos is not None)


def test_a_stop_request_ends_the_run_at_a_step_and_keeps_the_rows(mission):
    from auvcosim.orchestrator.cosim.errors import Interrupted
    from auvcosim.orchestrator.cosim.interrupt import request_stop, stop_on_signals

    sc, system, exp, ours = mission
    long = replace(exp, stop_time=400.0)
    with stop_on_signals():         # what run does; request_stop is what its SIGINT handler does
        res = run_ecos(system, long, Placement(isolate=frozenset({"controller"})), parameter_set=sc.name,
                       progress=_stop_at(5, request_stop))
    assert res.status == "interrupted" and isinstance(res.error, Interrupted) and res.stopped_by == "SIGINT"
    k = len(res.time)
    assert 5 <= k < long.n_steps + 1 and res.error.time == (k - 1) * 0.5
    m = min(k, len(ours.time))
    np.testing.assert_array_equal(res.values[:m], ours.values[:m])


def test_sources_point_at_their_placement(mission, tmp_path):
    import zipfile

    from auvcosim.orchestrator.cosim.ssp import export_ssp

    sc, system, exp, _ = mission
    ssp = export_ssp(system, exp, tmp_path / "s.ssp", name=sc.name)
    out = proxied_ssp(ssp, tmp_path / "p.ssp", Placement.parse(False, ["controller=127.0.0.1:9"]))
    ssd = zipfile.ZipFile(out).read("SystemStructure.ssd").decode()
    assert 'source="proxyfmu://127.0.0.1:9?file=resources/controller.fmu"' in ssd
    assert 'source="resources/plant.fmu"' in ssd and 'source="resources/plant.ssv"' in ssd


# -- the booter: serve ------------------------------------------------------------------------------------

def test_serve_refuses_without_allow_remote_and_states_the_exposure(capsys):
    assert main(["serve", "--port", "9"]) == 2           # the CLI's entry point, in this process
    err = capsys.readouterr().err
    assert "every network interface" in err and "no authentication" in err
    assert "run it on this machine" in err and "--allow-remote" in err


def test_serve_refuses_a_port_in_use(capsys):
    port = _free_port()
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))
        s.listen()
        assert port_in_use(port)
        assert main(["serve", "--port", str(port), "--allow-remote", "--duration", "5"]) == 2
        assert f"--port {port}: the port is in use on this machine" in capsys.readouterr().err
        with pytest.raises(ConfigurationError, match="in use"):
            Booter(port).start()


def _toml(tmp_path, duration: float) -> Path:
    text = EXAMPLE.read_text().replace("duration = 400.0", f"duration = {duration}")
    assert f"duration = {duration}" in text
    path = tmp_path / "dcal_noise.toml"
    path.write_text(text)
    return path


def test_cli_isolated_and_remote_results_equal_run_jacobi(tmp_path, built_fmus):
    env = dict(os.environ, AUVCOSIM_FMU_DIR=str(built_fmus["plant"].parent))
    scen = _toml(tmp_path, 20.0)
    port = _free_port()
    before = _proxyfmu_processes()
    serve = subprocess.Popen(CLI + ["serve", "--port", str(port), "--allow-remote", "--duration", "120", "--out",
                                    str(tmp_path / "serve")], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                             # Ctrl-C as in a terminal, also when this suite runs with SIGINT ignored (started in
                             # the background by a non-interactive shell: serve would then rightly ignore it)
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        assert serve.stdout.readline().startswith("serving proxyfmu's booter on 0.0.0.0:")
        runs = {"jacobi": ["--algorithm", "jacobi"], "isolate": ["--engine", "ecos", "--isolate"],
                "remote": ["--engine", "ecos", "--remote", f"controller=127.0.0.1:{port}"]}
        for name, extra in runs.items():      # the CLI's entry point in this process: no interpreter start-up
            assert main(["run", str(scen), "--out", str(tmp_path / name), "--fmu-dir", str(env["AUVCOSIM_FMU_DIR"])]
                        + extra) == 0, name
        ref = (tmp_path / "jacobi" / "results.csv").read_bytes()
        assert (tmp_path / "isolate" / "results.csv").read_bytes() == ref
        assert (tmp_path / "remote" / "results.csv").read_bytes() == ref
    finally:
        serve.send_signal(signal.SIGINT)
        out, err = serve.communicate(timeout=30)
    assert serve.returncode == 0 and "no proxyfmu process left" in out, err
    assert (tmp_path / "serve" / "booter.log").is_file() and (tmp_path / "serve" / "controller.txt").is_file()
    assert _ours_before(before) == []


# -- faults across the split ---------------------------------------------------------------------------------

def test_booter_not_reachable(mission):
    sc, system, exp, _ = mission
    port = _free_port()                             # nobody listens there
    with pytest.raises(SimulationError) as info:
        run_ecos(system, exp, Placement.parse(False, [f"controller=127.0.0.1:{port}"]), parameter_set=sc.name)
    msg = str(info.value)
    assert info.value.instance == "controller" and info.value.time == 0.0
    assert f"block 'controller' on 127.0.0.1:{port}: the booter there is not reachable (start, t = 0 s)" in msg


def _stop_at(k_stop: int, action):
    fired = []

    def progress(k, n):
        if k >= k_stop and not fired:
            fired.append(k)
            action()
    return progress


def test_booter_killed_mid_run_names_block_host_and_time_and_keeps_the_rows(mission, tmp_path):
    sc, system, exp, ours = mission
    port = _free_port()
    before = _proxyfmu_processes()
    with Booter(port, tmp_path / "boot") as booter:
        res = run_ecos(system, exp, Placement.parse(False, [f"controller=127.0.0.1:{port}"]),
                       parameter_set=sc.name, progress=_stop_at(10, booter.stop))
    err = res.error
    assert res.status == "error" and isinstance(err, BlockLost)
    assert (err.instance, err.host) == ("controller", f"127.0.0.1:{port}")
    k = len(res.time)
    assert 10 < k < len(ours.time) and err.time == (k - 1) * 0.5
    assert str(err).startswith(f"block 'controller' on 127.0.0.1:{port}: the proxyfmu process on 127.0.0.1:{port} "
                               f"ended or the booter there was stopped during the step at t = {err.time:g} s")
    assert f"{k} rows kept" in str(err)
    _same(res, ours, rows=k)
    assert _ours_before(before) == []


def test_one_remote_process_killed_mid_run(mission, tmp_path):
    sc, system, exp, ours = mission
    port = _free_port()
    before = _proxyfmu_processes()

    def kill_the_controllers_process():
        for pid in _ours_before(before):
            if "--instanceName controller" in Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode():
                os.kill(int(pid), signal.SIGKILL)

    with Booter(port, tmp_path / "boot"):
        res = run_ecos(system, exp, Placement.parse(False, [f"controller=127.0.0.1:{port}",
                                                            f"guidance=127.0.0.1:{port}"]),
                       parameter_set=sc.name, progress=_stop_at(10, kill_the_controllers_process))
    assert res.status == "error" and isinstance(res.error, BlockLost), res.error
    assert res.error.instance == "controller", str(res.error)
    assert f"127.0.0.1:{port}" in str(res.error)
    _same(res, ours, rows=len(res.time))
    assert _ours_before(before) == []


EXP = Experiment(stop_time=10.0, algorithm=Algorithm.JACOBI,
                 record=(("plant", "x"), ("plant", "psi"), ("controller", "tau_N"), ("fault", "out3")))


def test_a_crash_in_an_isolated_fmu_leaves_the_master_standing(built_fmus, fault_fmu):
    clean = CoSimulation(fault_system(built_fmus, fault_fmu, 0)).run(EXP)
    # today, in-process, the crash takes the master with it: the process aborts and nothing is kept
    code = ("import sys, pickle; from auvcosim.orchestrator.cosim.master import CoSimulation; "
            "s, e = pickle.load(sys.stdin.buffer); CoSimulation(s).run(e); print('survived')")
    import pickle

    proc = subprocess.run([sys.executable, "-c", code], input=pickle.dumps((fault_system(built_fmus, fault_fmu, 5),
                                                                            EXP)), capture_output=True, timeout=120)
    assert proc.returncode == -signal.SIGABRT and b"survived" not in proc.stdout
    # isolated, the block's own process dies; the master names it and keeps the rows before it
    before = _proxyfmu_processes()
    res = run_ecos(fault_system(built_fmus, fault_fmu, 5), EXP, Placement(isolate=True))
    err = res.error
    assert res.status == "error" and isinstance(err, BlockLost) and (err.instance, err.host) == ("fault", "localhost")
    assert err.time == 4.5 and len(res.time) == 10
    assert str(err).startswith("block 'fault' on localhost: its own proxyfmu process on this machine ended during "
                               "the step at t = 4.5 s") and "10 rows kept (t = 0 .. 4.5 s)" in str(err)
    _same(res, clean, rows=10)
    assert _ours_before(before) == []
    print(f"\ncrash: {err}")


def test_a_hang_in_an_isolated_fmu_is_stopped_after_the_step_timeout(built_fmus, fault_fmu):
    clean = CoSimulation(fault_system(built_fmus, fault_fmu, 0)).run(EXP)
    before = _proxyfmu_processes()
    t0 = time.monotonic()
    res = run_ecos(fault_system(built_fmus, fault_fmu, 4, hang_seconds=600.0), EXP, Placement(isolate=True),
                   step_timeout=2.0)
    assert time.monotonic() - t0 < 120
    err = res.error
    assert res.status == "timeout" and isinstance(err, BlockTimeout)
    print(f"\nhang: {err}")
    assert (err.instance, err.host, err.time, err.timeout) == ("fault", "localhost", 4.5, 2.0)
    assert str(err).startswith("block 'fault' on localhost: no answer to the step at t = 4.5 s within the step "
                               "timeout of 2 s")
    _same(res, clean, rows=10)
    assert _ours_before(before) == []


def test_the_6dof_system_isolated_and_remote_equals_our_jacobi_master(built_fmus, tmp_path):
    """docs/examples/dive_and_steer.toml (the 6-DOF blocks) over 5 s: controller6 isolated, then on a
    loopback booter, bit for bit our Jacobi master."""
    sc = replace(load_scenario(ROOT / "docs" / "examples" / "dive_and_steer.toml"), bounds={},
                 algorithm=Algorithm.JACOBI)
    sc = replace(sc, mission=replace(sc.mission, duration=5.0))
    system = scenario_system(sc, built_fmus)
    exp = scenario_experiment(sc, system)
    ours = CoSimulation(system).run(exp)
    assert ours.status == "ok" and "controller6" in [c.name for c in system.components]
    before = _proxyfmu_processes()
    _same(run_ecos(system, exp, Placement(isolate=frozenset({"controller6", "plant6"})), parameter_set=sc.name), ours)
    port = _free_port()
    with Booter(port, tmp_path / "boot"):
        _same(run_ecos(system, exp, Placement.parse(False, [f"controller6=127.0.0.1:{port}"]),
                       parameter_set=sc.name), ours)
    assert _ours_before(before) == []
