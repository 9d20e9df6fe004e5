"""Other importers get the scenario: the one-name SSP parameter set in ecos, scenario-built FMUs,
the closed loop as one FMU, fmpy.ssp's semantics, and the interop matrix (every importer installed,
the one-FMU form in fmpy, libcosim, ecos and the plain C host)."""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from auvcosim.orchestrator.cosim import hosts
from auvcosim.orchestrator.cosim.master import Algorithm, CoSimulation, Component, System, read_interface
from auvcosim.orchestrator.auv.runner import run_scenario, scenario_experiment, scenario_system
from auvcosim.orchestrator.auv.scenario import load_scenario
from auvcosim.orchestrator.cosim.ssp import export_ssp

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "dcal_noise.toml"


def _need(module):
    """Skip (with the install command) when an importer is missing -- CI installs every one."""
    try:
        hosts.require(module)
    except hosts.HostMissing as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def scenario():
    """DCAL adaptive with noise, a non-zero initial state and theta^(0) = 0.8 theta: nothing default."""
    return replace(load_scenario(EXAMPLE), bounds={})


def _types(fmus, record):
    return {f"{i}.{v}": read_interface(fmus[i])[1][v].type for i, v in record}


def _assert_bits(ours, theirs, key=lambda i, v: f"{i}.{v}", what=""):
    compared = 0
    for name in ours.names:
        inst, var = name.split(".", 1)
        if key(inst, var) in theirs:
            np.testing.assert_array_equal(theirs[key(inst, var)], ours[name], err_msg=f"{what}: {name}")
            compared += 1
    assert compared >= 20, what


def test_ecos_applies_the_scenario_by_its_one_parameter_set_name(scenario, built_fmus, tmp_path):
    """Every .ssv is named after the scenario: ecos's init(parameter_set=name) applies all of it and
    equals our Jacobi master bit for bit over 400 s; a plain init() applies none (the defaults run)."""
    _need("ecospy")
    sc = replace(scenario, algorithm=Algorithm.JACOBI)
    system = scenario_system(sc, built_fmus)
    ssp = export_ssp(system, scenario_experiment(sc), tmp_path / "s.ssp", name=sc.name)
    ours = CoSimulation(system).run(scenario_experiment(sc))
    assert ours.status == "ok" and len(ours.time) == 801
    record = [tuple(n.split(".", 1)) for n in ours.names]
    theirs = hosts.run_ecos_ssp(ssp, record, _types(built_fmus, record), 400.0, 0.5, parameter_set=sc.name)
    np.testing.assert_array_equal(theirs["time"], ours.time)
    _assert_bits(ours, theirs, what="ecos")
    plain = hosts.run_ecos_ssp(ssp, [("controller", "theta_hat[1]")], {"controller.theta_hat[1]": "Real"},
                               1.0, 0.5, parameter_set=None)
    assert plain["controller.theta_hat[1]"][0] != ours["controller.theta_hat[1]"][0]


def test_scenario_built_fmus_run_the_scenario_without_parameters(scenario, built_fmus, tmp_path):
    from fmpy import read_model_description, simulate_fmu
    from fmpy.validation import validate_fmu

    from auvcosim.fmus.build import FMUS_ROOT, is_stale, read_build_record
    from auvcosim.orchestrator.auv.auv_system import component_parameters
    from auvcosim.orchestrator.cosim.integrity import check_fmu_integrity
    from auvcosim.orchestrator.auv.interop import build_scenario_fmus

    fmus = build_scenario_fmus(scenario, tmp_path)
    params = component_parameters(scenario.mission)
    for name, path in fmus.items():
        assert validate_fmu(str(path)) == [] and check_fmu_integrity(path) == [], name
        record = read_build_record(path)
        assert record["scenario"] == "dcal-noise" and record["start_overrides"] == sorted(params[name])
        assert is_stale(FMUS_ROOT / name, path)                          # not a default build ...
        assert not is_stale(FMUS_ROOT / name, path, starts=params[name])  # ... but this scenario's
        assert is_stale(FMUS_ROOT / name, built_fmus[name], starts=params[name])
        starts = {v.name: v.start for v in read_model_description(str(path)).modelVariables}
        for p, value in params[name].items():
            want = ("true" if value else "false") if isinstance(value, bool) else value
            assert type(want)(starts[p]) == want, (name, p)
    # the slave's own defaults: fmpy sets no start value itself
    ctl = simulate_fmu(str(fmus["controller"]), stop_time=0.5, output_interval=0.5)
    assert ctl["theta_hat[1]"][0] == params["controller"]["theta0[1]"] != 6009.1326
    plant = simulate_fmu(str(fmus["plant"]), stop_time=0.5, output_interval=0.5)
    assert plant["u"][0] == 1.5 and plant["v"][0] == 0.33
    # the whole loop with no parameter set at all equals the scenario run bit for bit
    short = replace(scenario, mission=replace(scenario.mission, duration=100.0))
    ref = run_scenario(short, fmu_dir=built_fmus["plant"].parent, plots=False).result
    system = scenario_system(short, fmus)
    bare = System(tuple(Component(c.name, c.fmu, {}) for c in system.components), system.connections, system.order)
    res = CoSimulation(bare).run(scenario_experiment(short))
    assert res.status == "ok" and len(res.time) == 201
    for n in ref.names:
        np.testing.assert_array_equal(res[n], ref[n], err_msg=n)


@pytest.mark.parametrize("algorithm", [Algorithm.GAUSS_SEIDEL, Algorithm.JACOBI])
def test_the_closed_loop_as_one_fmu_equals_our_master(scenario, built_fmus, tmp_path, algorithm):
    _need("fmu_manipulation_toolbox")
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    from auvcosim.orchestrator.auv.interop import CONTAINER_OUTPUTS, TUNABLE, export_fmu

    sc = replace(scenario, algorithm=algorithm)
    build = export_fmu(sc, tmp_path / "loop.fmu", fmu_dir=built_fmus["plant"].parent)
    assert validate_fmu(str(build.path)) == []
    res = simulate_fmu(str(build.path), stop_time=400, output_interval=0.5)
    ours = run_scenario(sc, fmu_dir=built_fmus["plant"].parent, plots=False).result
    assert len(res) == len(ours.time) == 801
    np.testing.assert_array_equal(res["time"], ours.time)
    for name, (inst, var) in CONTAINER_OUTPUTS.items():
        np.testing.assert_array_equal(res[name].astype(float), ours[f"{inst}.{var}"], err_msg=name)
    names = set(res.dtype.names)
    assert {"x", "x_m", "psi_d", "tau_N", "theta_hat[8]", "u_hat"} <= names
    from fmpy import read_model_description

    params = {v.name: v for v in read_model_description(str(build.path)).modelVariables
              if v.causality == "parameter"}
    assert set(params) == {f"{i}.{p}" for i, ps in TUNABLE.items() for p in ps}
    assert float(params["guidance.u_c"].start) == 1.5                 # the scenario's value
    if algorithm is Algorithm.JACOBI:
        # a tuned parameter reaches the embedded FMU: equals our master with that parameter. (Also a
        # regression test: after one of our runs fmpy's logger proxy pointed at freed memory, and this
        # simulate_fmu, whose container logs at fmi2Instantiate, crashed the process.)
        import gc

        gc.collect()
        tuned = simulate_fmu(str(build.path), stop_time=50, output_interval=0.5,
                             start_values={"controller.K_D[3]": 9000.0})
        system = scenario_system(replace(sc, mission=replace(sc.mission, duration=50.0)), built_fmus)
        ctl = system.component("controller")
        system = system.replace_component("controller", ctl.fmu, {**ctl.parameters, "K_D[3]": 9000.0})
        mine = CoSimulation(system).run(replace(scenario_experiment(sc), stop_time=50.0))
        np.testing.assert_array_equal(tuned["tau_N"], mine["controller.tau_N"])
        assert not np.array_equal(tuned["tau_N"], ours["controller.tau_N"][:101])


def test_fmpy_simulate_ssp_is_our_jacobi_master_with_zero_initial_inputs(scenario, built_fmus, tmp_path):
    """fmpy's simulate_ssp: no propagation at initialisation, 0 on every connected input for the first
    step, rows labelled with the time before the step -- reproduced bit for bit by
    InitialInputs.ZERO; the default (propagated) Jacobi run differs."""
    from auvcosim.orchestrator.cosim.foreign import fmpy_ssp_semantics, run_fmpy_ssp

    sc = replace(scenario, algorithm=Algorithm.JACOBI, mission=replace(scenario.mission, duration=50.0))
    system = scenario_system(sc, built_fmus)
    exp = scenario_experiment(sc)
    ssp = export_ssp(system, exp, tmp_path / "s.ssp", name=sc.name)
    theirs = run_fmpy_ssp(ssp, 50.0, 0.5)
    mine = fmpy_ssp_semantics(system, exp)
    assert len(theirs) == 100 and theirs["time"][-1] == 49.5
    np.testing.assert_array_equal(theirs["time"], mine["time"])
    compared = 0
    for name in mine:
        if name != "time" and name in theirs.dtype.names:
            np.testing.assert_array_equal(theirs[name], mine[name], err_msg=name)
            compared += 1
    assert compared >= 30
    plain = CoSimulation(system).run(exp)
    assert not np.array_equal(plain["plant.x"][1:], theirs["plant.x"])
    # without parameter_set it applies none of the SSD's bindings (fmpy 0.3.x): the FMUs' defaults run
    from fmpy.ssp.simulation import simulate_ssp

    bare = simulate_ssp(str(ssp), stop_time=1.0, step_size=0.5)
    assert bare["controller.theta_hat[1]"][0] != theirs["controller.theta_hat[1]"][0]


def test_cli_build_fmus_scenario_export_fmu_and_interop(built_fmus, tmp_path, monkeypatch, capsys):
    import csv

    from auvcosim.orchestrator.cli import main

    _need("fmu_manipulation_toolbox")
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(built_fmus["plant"].parent))
    assert main(["build-fmus", "--scenario", str(EXAMPLE)]) == 2           # needs its own folder
    assert "needs --out" in capsys.readouterr().err
    assert main(["export-fmu", str(EXAMPLE), str(tmp_path / "loop3.fmu"), "--fmi", "3"]) == 0
    assert "FMI 3" in capsys.readouterr().out
    assert main(["validate", str(tmp_path / "loop3.fmu")]) == 0
    assert main(["interop", str(EXAMPLE), "--out", str(tmp_path / "io"), "--duration", "20"]) == 0
    printed = capsys.readouterr().out
    rows = list(csv.DictReader(open(tmp_path / "io" / "interop.csv")))
    assert rows[0]["importer"] == "auv-cosim gauss-seidel" and rows[0]["reference"] == "in-process loop"
    assert len(rows) == 16 and all(r["importer"] in printed for r in rows)
    for r in rows:
        if r["status"] == "ok":
            assert r["steps"] == "40", r
            assert r["max_rel_diff"] in ("", "0"), r      # every importer: bit for bit
        else:
            assert r["status"] == "skipped" and r["note"], r   # never failed; says why / how to install
    ok = {r["importer"] for r in rows if r["status"] == "ok"}
    assert {"auv-cosim jacobi", "fmpy.ssp (SSP)", "one FMU (gauss-seidel) in fmpy"} <= ok


@pytest.mark.parametrize("verb", ["export-fmu", "interop"])
def test_help_of_the_new_verbs(verb, capsys):
    from auvcosim.orchestrator.cli import main

    with pytest.raises(SystemExit) as info:
        main([verb, "--help"])
    assert info.value.code == 0 and "usage: auv-cosim" in capsys.readouterr().out


def test_the_default_build_never_overwrites_a_scenario_build_silently(scenario, tmp_path):
    from auvcosim.orchestrator.auv.auv_system import ensure_fmus, scenario_builds
    from auvcosim.orchestrator.auv.interop import build_scenario_fmus
    from auvcosim.orchestrator.cosim.errors import ConfigurationError

    build_scenario_fmus(replace(scenario, components={n: ("x", None) for n in ("sensors", "observer", "guidance",
                                                                                  "controller")}), tmp_path)
    assert scenario_builds(tmp_path) == {"plant": "dcal-noise"}
    with pytest.raises(ConfigurationError, match=r"plant.fmu was built for scenario 'dcal-noise'"):
        ensure_fmus(tmp_path)


def test_max_rel_diff_is_relative_above_one_absolute_below():
    from auvcosim.orchestrator.auv.interop import max_rel_diff

    ref = {"a": np.array([0.0, 1e-3, 200.0]), "b": np.array([5.0, 5.0, 5.0])}
    keys = [("a", "a"), ("b", "b"), ("c", "c")]          # 'c': not in the host's result, left out
    assert max_rel_diff(ref, {"a": ref["a"].copy(), "b": ref["b"] + 0.0}, keys) == 0.0
    assert max_rel_diff(ref, {"a": ref["a"] + [0, 0, 2e-6], "b": ref["b"]}, keys) == pytest.approx(1e-8)
    assert max_rel_diff(ref, {"a": ref["a"] + [0, 4e-9, 0], "b": ref["b"]}, keys) == pytest.approx(4e-9)
    assert max_rel_diff(ref, {"a": ref["a"][:2]}, keys) == np.inf
    assert max_rel_diff(ref, {"a": np.array([np.nan, 1e-3, 200.0])}, keys) == np.inf
