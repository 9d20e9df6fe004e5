"""The AUV system through the FMI 3.0 builds of its FMUs, and mixed FMI 2.0 / FMI 3.0 systems.

The FMI 3.0 FMUs run the same Python as the FMI 2.0 ones, so every run must give the same bits:
``run --fmi 3`` against ``run`` (Gauss-Seidel and Jacobi), a system whose FMUs are of both standards,
the SSP of the FMI 3.0 FMUs in ecos against our Jacobi mode.
"""
from __future__ import annotations

import sys
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from auvcosim.orchestrator.auv.runner import run_scenario, scenario_experiment, scenario_system
from auvcosim.orchestrator.auv.scenario import Scenario, load_scenario
from auvcosim.orchestrator.cosim.master import Algorithm, CoSimulation, read_interface
from auvcosim.orchestrator.cosim.ssp import export_ssp, load_ssp





NOISY = Path(__file__).resolve().parents[2] / "docs" / "examples" / "dcal_noise.toml"


def _dirs(built_fmus, built_fmus3):
    return built_fmus["plant"].parent, built_fmus3["plant"].parent.parent


@pytest.mark.parametrize("algorithm", [Algorithm.GAUSS_SEIDEL, Algorithm.JACOBI], ids=lambda a: a.value)
def test_run_fmi3_equals_the_fmi2_run_bit_for_bit(built_fmus, built_fmus3, algorithm):
    d2, d3 = _dirs(built_fmus, built_fmus3)
    sc = replace(Scenario(), algorithm=algorithm)
    a = run_scenario(sc, fmu_dir=d2, plots=False).result
    b = run_scenario(sc, fmu_dir=d3, plots=False, fmi=3).result
    assert a.status == b.status == "ok"
    assert a.names == b.names and len(a.time) == 801
    assert b.values.tobytes() == a.values.tobytes()
    assert np.ptp(a.values[:, a.names.index("plant.x")]) > 10.0   # the vehicle moves
    # pythonfmu3 put each FMU's resources folder first on sys.path; the master moved them behind the rest
    is_fmu = [Path(p, "slavemodule.txt").is_file() for p in sys.path]
    assert any(is_fmu) and is_fmu == sorted(is_fmu)


def test_a_mixed_fmi2_fmi3_system_gives_the_same_bits(built_fmus, built_fmus3):
    """Sensors and controller as FMI 3.0 FMUs, the rest FMI 2.0, in the noisy DCAL example (the
    sensors' generator in the loop; the guidance's Integer and Boolean outputs recorded)."""
    sc = load_scenario(NOISY)
    system = scenario_system(sc, built_fmus)
    for name in ("sensors", "controller"):
        system = system.replace_component(name, str(built_fmus3[name]))
    assert {read_interface(c.fmu)[0].fmiVersion for c in system.components} == {"2.0", "3.0"}
    exp = scenario_experiment(sc)
    mixed = CoSimulation(system).run(exp)
    pure = CoSimulation(scenario_system(sc, built_fmus)).run(exp)
    assert mixed.status == pure.status == "ok"
    assert mixed.values.tobytes() == pure.values.tobytes()


def test_an_fmi3_error_status_stops_the_run_with_the_fmus_message(built_fmus3):
    sc = Scenario()
    system = scenario_system(sc, built_fmus3)
    plant = system.component("plant")
    system = system.replace_component("plant", None, {**plant.parameters, "max_step": 500.0})
    res = CoSimulation(system).run(scenario_experiment(sc))
    assert res.status == "error"
    assert (res.error.instance, res.error.function, res.error.status) == ("plant", "fmi3DoStep", 3)
    assert any("max_step = 500.0 s is outside the allowed range [1e-06, 10.0] s" in line for line in res.logs["plant"])
    assert len(res.time) == 1     # the initial row is kept


def test_export_ssp_fmi3_holds_the_fmi3_fmus(built_fmus3, tmp_path):
    sc = Scenario()
    path = export_ssp(scenario_system(sc, built_fmus3), scenario_experiment(sc), tmp_path / "auv3.ssp")
    with zipfile.ZipFile(path) as z:
        fmus = [n for n in z.namelist() if n.endswith(".fmu")]
        assert len(fmus) == 5
        for n in fmus:
            assert z.read(n) == built_fmus3[n.split("/")[-1][:-4]].read_bytes()
    system, exp = load_ssp(path, tmp_path / "x")
    assert {read_interface(c.fmu)[0].fmiVersion for c in system.components} == {"3.0"}


def _ecos_rows(ssp, record, types, n_steps: int, h: float, parameter_set: str | None = None) -> np.ndarray:
    """Run an SSP in ecos (an independent C++ Jacobi master) and read ``record`` after 0 .. n steps.
    ecos applies exactly one parameter set, the one named (none without a name); its step_until(t)
    stops one step short of t: it is stepped a counted number of times."""
    try:
        import ecospy
        from ecospy.lib import EcosLib
    except (ImportError, OSError) as exc:   # OSError: its library without Debian's libtbb12
        pytest.skip(f"ecos: pip install ecospy (needs Debian libtbb12): {exc}")

    EcosLib.set_log_level("err")
    sim = ecospy.EcosSimulation(ssp_path=str(ssp), step_size=h)
    try:
        ok = sim.init(parameter_set=parameter_set) if parameter_set else sim.init()
        assert ok, EcosLib.get_last_error()
        getters = {"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool}
        rows = []
        for k in range(n_steps + 1):
            if k:
                sim.step()
            rows.append([float(getters[types[(a, b)]](f"{a}::{b}")) for a, b in record])
        sim.terminate()
    finally:
        sim.free()
    return np.array(rows)


@pytest.mark.parametrize("parameters", ["none", "scenario"])
def test_ecos_runs_the_fmi3_ssp_like_our_jacobi_mode(built_fmus3, tmp_path, parameters):
    """The FMI 3.0 FMUs with their declared defaults (noise on: the sensors' generator in the loop;
    ecos's plain ``init()`` applies no parameter set), and once more with the whole scenario as the
    SSP's one parameter set named after the scenario (ecos applies exactly one named set): ecos and
    our Jacobi master give the same bits over 100 s."""
    sc = replace(Scenario(), algorithm=Algorithm.JACOBI, mission=replace(Scenario().mission, duration=100.0))
    system = scenario_system(sc, built_fmus3)
    if parameters == "none":
        system = replace(system, components=tuple(replace(c, parameters={}) for c in system.components))
    exp = scenario_experiment(sc)
    ssp = export_ssp(system, exp, tmp_path / "fmi3.ssp", name=sc.name)
    ours = CoSimulation(system).run(exp)
    assert ours.status == "ok" and len(ours.time) == 201
    record = [tuple(n.split(".", 1)) for n in ours.names]
    types = {(a, b): read_interface(system.component(a).fmu)[1][b].type for a, b in record}
    theirs = _ecos_rows(ssp, record, types, 200, 0.5, parameter_set=None if parameters == "none" else sc.name)
    assert theirs.shape == ours.values.shape
    assert theirs.tobytes() == ours.values.tobytes()
    # in Jacobi mode the sensors sample the plant's heading of the previous point; the FMUs' defaults
    # have the noise on, the default scenario has it off
    noise = ours["sensors.psi_m"][1:] - ours["plant.psi"][:-1]
    if parameters == "none":
        assert np.all(np.abs(noise) <= np.deg2rad(1.0)) and np.count_nonzero(noise) > 150
    else:
        assert not np.any(noise)
    if parameters == "controller":   # the set reached the FMU: theta_hat(0) is the scenario's, not the default
        theta0 = system.component("controller").parameters["theta0[1]"]
        assert ours["controller.theta_hat[1]"][0] == theirs[0, ours.names.index("controller.theta_hat[1]")] == theta0


def test_a_watched_fmi3_run_gives_the_same_bits(built_fmus3):
    """run --fmi 3 --step-timeout: the FMI 3.0 FMUs in the watched child process (every fmi3 call
    reported to the watchdog), the rows as without it."""
    d3 = built_fmus3["plant"].parent.parent
    sc = replace(Scenario(), mission=replace(Scenario().mission, duration=30.0))
    a = run_scenario(sc, fmu_dir=d3, plots=False, fmi=3).result
    b = run_scenario(sc, fmu_dir=d3, plots=False, fmi=3, step_timeout=30.0).result
    assert a.status == b.status == "ok" and len(b.time) == 61
    assert b.values.tobytes() == a.values.tobytes()
