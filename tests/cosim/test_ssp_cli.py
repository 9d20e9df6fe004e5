"""SSP round trip, foreign hosts, scenario files and the command line."""
import json
import math
import zipfile

import numpy as np
import pytest

from auvcosim.models import sensors as sn
from auvcosim.orchestrator.auv.auv_system import auv_system
from auvcosim.orchestrator.auv.layout import SIGNALS, SIGNAL_MAP
from auvcosim.orchestrator.cli import main
from auvcosim.orchestrator.auv.mission import ControllerCase, MissionConfig
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.master import Algorithm, CoSimulation, Experiment
from auvcosim.orchestrator.auv.scenario import load_scenario, parse_scenario
from auvcosim.orchestrator.cosim.ssp import export_ssp, load_ssp

RECORD = tuple(SIGNAL_MAP[n] for n in SIGNALS[1:])


@pytest.fixture(scope="module")
def noisy_ssp(built_fmus, tmp_path_factory):
    cfg = MissionConfig(sensors=sn.SensorConfig(seed=4), duration=100.0).with_case(ControllerCase.ASB_ADAPTIVE)
    path = tmp_path_factory.mktemp("ssp") / "auv.ssp"
    export_ssp(auv_system(cfg, built_fmus), Experiment(stop_time=100.0, algorithm="jacobi", record=RECORD), path)
    return path


def test_ssp_round_trip_and_schema(noisy_ssp, built_fmus, tmp_path):
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(noisy_ssp), validate=True)   # fmpy's reader + the SSP 1.0 schema
    assert {c.name for c in ssd.system.elements} == {"plant", "sensors", "observer", "guidance", "controller"}
    system, exp = load_ssp(noisy_ssp, tmp_path / "x")
    assert exp.algorithm is Algorithm.JACOBI and exp.step_size == 0.5 and exp.stop_time == 100.0
    assert system.order == ("plant", "sensors", "observer", "guidance", "controller")
    assert system.component("sensors").parameters["seed"] == 4
    assert len(system.connections) == 32
    with zipfile.ZipFile(noisy_ssp) as zf:
        names = zf.namelist()
    assert names == sorted(names) and "resources/plant.ssv" in names


def test_export_is_reproducible(built_fmus, tmp_path):
    system = auv_system(MissionConfig(), built_fmus)
    a = export_ssp(system, Experiment(stop_time=400.0), tmp_path / "a.ssp")
    b = export_ssp(system, Experiment(stop_time=400.0), tmp_path / "b.ssp")
    assert a.read_bytes() == b.read_bytes()


def test_libcosim_runs_the_ssp_like_our_jacobi_mode(noisy_ssp, tmp_path):
    pytest.importorskip("libcosimpy")
    from auvcosim.orchestrator.cosim.foreign import run_libcosim

    system, exp = load_ssp(noisy_ssp, tmp_path / "x")
    from dataclasses import replace

    ours = CoSimulation(system).run(replace(exp, record=RECORD))
    assert ours.status == "ok"
    variables = [rv for rv in RECORD if rv[1] != "finished"]
    theirs = run_libcosim(noisy_ssp, exp.stop_time, exp.step_size, variables)
    np.testing.assert_allclose(theirs["time"], ours.time, rtol=0, atol=1e-9)
    for inst, var in variables:
        a, b = ours[f"{inst}.{var}"], theirs[f"{inst}.{var}"]
        assert np.max(np.abs(a - b) / np.maximum(np.abs(a), 1.0)) <= 1e-9, (inst, var)


def test_fmpy_simulate_ssp_loads_and_runs_it(noisy_ssp):
    from auvcosim.orchestrator.cosim.foreign import run_fmpy_ssp

    res = run_fmpy_ssp(noisy_ssp, 100.0, 0.5)
    assert len(res) == 200                      # rows labelled with the time before each step
    assert res["time"][0] == 0.0 and res["time"][-1] == 99.5
    x = res["plant.x"]
    assert np.all(np.isfinite(x)) and x[-1] > 50.0   # the parameters were applied: it heads for way-point 1
    # theta^(0) = 0.5 theta was applied (the FMU's default is the true theta)
    assert res["controller.theta_hat[1]"][0] == pytest.approx(0.5 * 6009.1326, rel=1e-3)


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_scenario_file_round_trip(tmp_path, built_fmus):
    p = _write(tmp_path, """
name = "dcal-noise"
[vehicle]
parameter_set = "healey_lienard"
[controller]
law = "dcal"
adaptive = false
[guidance]
waypoints = [[0, 0], [50, 0], [50, 50]]
u_c = 1.2
[noise]
enabled = true
seed = 7
position = 1.0
[observer]
method = "kalman"
use = true
[run]
duration = 20
algorithm = "jacobi"
record = ["plant.x", "controller.tau_N"]
[run.bounds]
"plant.u" = 5.0
""")
    sc = load_scenario(p)
    m = sc.mission
    assert sc.name == "dcal-noise" and m.parameter_set == "healey_lienard" and m.controller.law.value == "dcal"
    assert m.sensors.seed == 7 and m.sensors.bound_x == 1.0 and m.sensors.noise_enabled
    assert m.use_observer and m.observer.value == "kalman" and sc.algorithm is Algorithm.JACOBI
    assert sc.record == (("plant", "x"), ("controller", "tau_N")) and sc.bounds == {("plant", "u"): 5.0}
    assert m.initial_theta().tolist() == m.vehicle().theta.tolist()   # perfect model: the true theta


def test_bad_scenario_lists_every_problem(tmp_path):
    p = _write(tmp_path, """
colour = "red"
[controller]
law = "pid"
Gamma = "lots"
K_D = -1
[guidance]
waypoints = [[0, 0]]
rho0 = -3
[noise]
seed = 1.5
[run]
algorithm = "euler"
duration = "long"
[components.controller]
fmu = "nowhere.fmu"
""")
    with pytest.raises(ConfigurationError) as info:
        load_scenario(p)
    text = str(info.value)
    for needle in ("colour", "law = 'pid'", "Gamma = 'lots'", "K_D[0] = -1.0", "waypoints has 1 row",
                   "rho0 = -3.0", "seed = 1.5", "algorithm = 'euler'", "duration = 'long'", "nowhere.fmu"):
        assert needle in text, needle
    assert len(info.value.problems) >= 10
    with pytest.raises(ConfigurationError, match="not valid TOML"):
        load_scenario(_write(tmp_path, "[run\nduration=", "broken.toml"))


def test_component_swap_is_one_entry(tmp_path, built_fmus):
    """Swapping the controller for another FMU is one scenario entry; a mismatching one is
    reported before the run with every problem."""
    from auvcosim.orchestrator.auv.runner import run_scenario

    p = _write(tmp_path, f"""
[run]
duration = 5
[components.controller]
fmu = "{built_fmus['controller']}"
parameters = {{ law = 1, adaptive = false }}
""")
    out = run_scenario(load_scenario(p), fmu_dir=built_fmus["plant"].parent, plots=False)
    assert out.result.status == "ok"
    bad = _write(tmp_path, f"""
[components.controller]
fmu = "{built_fmus['observer']}"
""", "bad.toml")
    with pytest.raises(ConfigurationError) as info:
        run_scenario(load_scenario(bad), fmu_dir=built_fmus["plant"].parent, plots=False)
    assert sum("controller has no variable" in p for p in info.value.problems) >= 8


def test_cli_run_export_validate(tmp_path, built_fmus, monkeypatch, capsys):
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(built_fmus["plant"].parent))
    scen = _write(tmp_path, "[run]\nduration = 30\n[noise]\nenabled = true\n")
    assert main(["run", str(scen), "--out", str(tmp_path / "out")]) == 0
    meta = json.loads((tmp_path / "out" / "indices.json").read_text())
    assert meta["status"] == "ok" and meta["samples"] == 60 and set(meta["indices"]) == {"J_uv", "J_r", "J_psi", "J_tau"}
    for f in ("results.csv", "path.png", "states.png"):
        assert (tmp_path / "out" / f).stat().st_size > 0
    assert main(["export-ssp", str(scen), str(tmp_path / "s.ssp")]) == 0
    assert main(["validate", str(tmp_path / "s.ssp")]) == 0
    assert main(["validate", str(built_fmus["plant"])]) == 0
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"no zip")
    assert main(["validate", str(junk)]) == 2
    assert "not a valid zip" in capsys.readouterr().err


def test_cli_failed_run_exits_nonzero_and_keeps_partial_results(tmp_path, built_fmus, monkeypatch, capsys):
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(built_fmus["plant"].parent))
    scen = _write(tmp_path, '[run]\nduration = 60\n[run.bounds]\n"plant.x" = 10.0\n')
    assert main(["run", str(scen), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert "plant.x" in err and "exceeds its bound" in err
    meta = json.loads((tmp_path / "out" / "indices.json").read_text())
    assert meta["status"] == "diverged" and 0 < meta["samples"] < 120
    rows = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert len(rows) == meta["samples"] + 2


@pytest.mark.parametrize("verb", [[], ["run"], ["export-ssp"], ["build-fmus"], ["validate"], ["mission"],
                                  ["reproduce"], ["bench"], ["sweep"]])
def test_help_for_every_verb(verb, capsys):
    with pytest.raises(SystemExit) as info:
        main(verb + ["--help"])
    assert info.value.code == 0
    assert "usage: auv-cosim" in capsys.readouterr().out
