"""The 6-DOF system through every command, from a scenario file (docs/examples/dive_and_steer.toml):
run (Gauss-Seidel, Jacobi, FMI 3, the watchdog), export-ssp in ecos and libcosim, export-fmu, compare,
sweep, interop, build-fmus --scenario; the refusal of an FMU of the other DOF set; the 6-DOF scenario keys.
The missions are short (a few seconds of the diving mission) to keep the suite fast."""
import csv
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from auvcosim.models.npsauv6 import Plant6
from auvcosim.orchestrator.auv.auv_system import dof_problems, run_cosim
from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
from auvcosim.orchestrator.auv.layout import PLANAR, SPATIAL, layout_of
from auvcosim.orchestrator.auv.mission import ControllerCase, Mission6Config, MissionConfig
from auvcosim.orchestrator.auv.runner import scenario_experiment, scenario_system
from auvcosim.orchestrator.auv.scenario import load_scenario, parse_scenario
from auvcosim.orchestrator.cosim.tomlfile import tomllib
from auvcosim.orchestrator.cli import main
from auvcosim.orchestrator.cosim import hosts
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.master import Algorithm, CoSimulation

EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"
DIVE = EXAMPLES / "dive_and_steer.toml"
SHORT = 10.0   # [s] of the diving mission in these tests


def _need(module):
    try:
        hosts.require(module)
    except hosts.HostMissing as exc:
        pytest.skip(str(exc))


def _short(path: Path, tmp_path: Path, duration: float = SHORT, **sections) -> Path:
    """A copy of the scenario file ``path`` with a shorter [run] duration (and other keys changed)."""
    data = tomllib.loads(path.read_text())
    data.setdefault("run", {})["duration"] = duration
    for section, keys in sections.items():
        data.setdefault(section, {}).update(keys)
    lines = []
    for key in ("name", "description"):
        if key in data:
            lines.append(f"{key} = {json.dumps(data.pop(key))}")
    for section, table in data.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in table.items()]
    out = tmp_path / f"{path.stem}_short.toml"
    out.write_text("\n".join(lines) + "\n")
    return out


def _columns(path: Path) -> dict:
    with open(path) as fh:
        rows = list(csv.reader(fh))
    head, body = rows[0], np.array(rows[1:], dtype=float)
    return {name: body[:, i] for i, name in enumerate(head)}


@pytest.fixture(scope="module")
def fmu_dir(built_fmus):
    return built_fmus["plant"].parent


def test_the_example_is_the_6dof_study_mission():
    """dive_and_steer.toml is the 6-DOF study's Table 2 ASB adaptive run (mission, gains, noise, seed)."""
    sc = load_scenario(DIVE)
    study = Mission6Config(sensors=replace(Mission6Config().sensors,
                                           planar=replace(Mission6Config().sensors.planar, noise_enabled=True,
                                                          seed=0))).with_case(ControllerCase.ASB_ADAPTIVE)
    assert sc.mission == study and sc.mission.dof == 6 and layout_of(sc.mission) is SPATIAL
    hl = load_scenario(EXAMPLES / "healey_lienard_dive.toml").mission
    assert hl.plant is Plant6.HEALEY_LIENARD and hl.controller.law.value == "dcal" and hl.controller.adaptive


@pytest.mark.parametrize("options", [[], ["--algorithm", "jacobi"], ["--step-timeout", "10"], ["--fmi", "3"],
                                     ["--realtime", "1000"]],
                         ids=["gauss-seidel", "jacobi", "step-timeout", "fmi3", "realtime"])
def test_run_writes_depth_and_attitude_columns(options, fmu_dir, built_fmus3, tmp_path, capsys):
    """Every run form of the 6-DOF scenario: results.csv with the depth and attitude columns; Gauss-Seidel
    (FMI 2 or 3, watched or not) equals the in-process 6-DOF loop bit for bit, Jacobi does not."""
    fmus = built_fmus3["plant6"].parent.parent if "--fmi" in options else fmu_dir
    path = _short(DIVE, tmp_path)
    assert main(["run", str(path), "--out", str(tmp_path / "D"), "--fmu-dir", str(fmus)] + options) == 0
    assert "J_theta" in capsys.readouterr().out
    cols = _columns(tmp_path / "D" / "results.csv")
    for name in ("plant6.z", "plant6.phi", "plant6.theta", "plant6.psi", "sensors6.z_m", "guidance6.pos_d_heave",
                 "controller6.tau_Z", "controller6.tau_M"):
        assert name in cols, name
    assert cols["plant6.z"][-1] > 0.05                               # it dives (z is down)
    meta = json.loads((tmp_path / "D" / "indices.json").read_text())
    assert meta["dof"] == 6 and meta["status"] == "ok" and set(meta["indices"]) >= {"J_z", "J_phi", "J_theta"}
    ref = run_closed_loop(load_scenario(path).mission)
    same = all(np.array_equal(cols[f"{i}.{v}"], ref[n])
               for n, (i, v) in SPATIAL.signal_map(ref.config.n_theta).items())
    assert same is ("jacobi" not in options)
    assert (meta["indices"] == ref.indices) is ("jacobi" not in options)


def test_6dof_jobs_run_on_the_study_pool(fmu_dir):
    """The study's job runner takes 6-DOF missions as they are (the twin study's API): two workers, the
    same indices as run_cosim in this process."""
    from auvcosim.orchestrator.study.reproduce import Job, run_jobs

    base = Mission6Config(duration=SHORT)
    jobs = [Job.of("npsauv_6dof", "t1", (c.key,), base.with_case(c)) for c in (ControllerCase.ASB_ADAPTIVE,
                                                                               ControllerCase.PD)]
    out = run_jobs(jobs, fmu_dir, workers=2)
    for job in jobs:
        assert out[job.label].status == "ok"
        assert out[job.label].indices == run_cosim(job.mission, {n: fmu_dir / f"{n}.fmu" for n in SPATIAL.fmus})[0].indices


def test_export_ssp_runs_in_ecos_and_libcosim_equal_to_our_jacobi(fmu_dir, tmp_path):
    _need("ecospy")
    _need("libcosimpy")
    from auvcosim.orchestrator.cosim.foreign import run_libcosim
    from auvcosim.orchestrator.cosim.master import read_interface

    path = _short(DIVE, tmp_path)
    assert main(["export-ssp", str(path), str(tmp_path / "dive.ssp"), "--fmu-dir", str(fmu_dir)]) == 0
    sc = replace(load_scenario(path), algorithm=Algorithm.JACOBI)
    system = scenario_system(sc, {n: fmu_dir / f"{n}.fmu" for n in SPATIAL.fmus})
    ours = CoSimulation(system).run(scenario_experiment(sc, system))
    assert ours.status == "ok"
    record = [tuple(n.split(".", 1)) for n in ours.names]
    types = {f"{i}.{v}": read_interface(fmu_dir / f"{i}.fmu")[1][v].type for i, v in record}
    ecos = hosts.run_ecos_ssp(tmp_path / "dive.ssp", record, types, SHORT, 0.5, parameter_set=sc.name)
    real = [(i, v) for i, v in record if types[f"{i}.{v}"] != "Boolean"]
    libcosim = run_libcosim(tmp_path / "dive.ssp", SHORT, 0.5, real)
    for theirs in (ecos, libcosim):
        compared = 0
        for name in ours.names:
            if name in theirs:
                np.testing.assert_array_equal(theirs[name], ours[name], err_msg=name)
                compared += 1
        assert compared > 80


def test_export_fmu_of_the_6dof_loop_validates_and_equals_our_run(fmu_dir, tmp_path):
    _need("fmu_manipulation_toolbox")
    from fmpy import simulate_fmu

    path = _short(DIVE, tmp_path)
    assert main(["export-fmu", str(path), str(tmp_path / "loop6.fmu"), "--fmu-dir", str(fmu_dir)]) == 0
    assert main(["validate", str(tmp_path / "loop6.fmu")]) == 0
    res = simulate_fmu(str(tmp_path / "loop6.fmu"), stop_time=SHORT, output_interval=0.5)
    ref = run_closed_loop(load_scenario(path).mission)
    compared = 0
    for name, (inst, var) in SPATIAL.signal_map(ref.config.n_theta).items():
        if var in res.dtype.names:
            np.testing.assert_array_equal(res[var].astype(float), ref[name], err_msg=name)
            compared += 1
    assert compared > 80 and {"z", "theta", "tau_M", "theta_hat[31]", "w_hat"} <= set(res.dtype.names)


def test_compare_the_6dof_pd_and_asb_adaptive(fmu_dir, tmp_path, capsys):
    path = _short(DIVE, tmp_path)
    assert main(["compare", "--scenario", str(path), "--controller", "pd", "--controller", "asb_adaptive",
                 "--out", str(tmp_path / "cmp"), "--fmu-dir", str(fmu_dir), "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "J_theta" in out and "J_z" in out
    rows = {r["index"]: r for r in csv.DictReader(open(tmp_path / "cmp" / "compare.csv"))}
    assert set(rows) == set(SPATIAL.index_names)
    pd_cfg = load_scenario(path).mission.with_case(ControllerCase.PD)
    assert float(rows["J_z"]["pd"]) == run_closed_loop(pd_cfg).indices["J_z"]      # the built-in 6-DOF PD
    assert float(rows["J_tau"]["pd"]) != float(rows["J_tau"]["asb_adaptive"])
    assert (tmp_path / "cmp" / "compare_errors.png").is_file()


def test_a_foreign_6dof_controller_is_checked_against_the_6dof_contract(fmu_dir, tmp_path, capsys):
    """The project's controller6 FMU fits the 6-DOF contract; the 3-DOF controller is refused for it
    before anything runs, with the mismatch named."""
    from auvcosim.orchestrator.auv import controller_interface as ci

    fmus = {n: fmu_dir / f"{n}.fmu" for n in PLANAR.fmus + SPATIAL.fmus}
    assert ci.controller_problems(fmus["controller6"], fmus, layout=SPATIAL) == []
    problems = ci.controller_problems(fmus["controller"], fmus, layout=SPATIAL)
    assert problems and any("pos_d_heave" in p for p in problems)
    path = _short(DIVE, tmp_path)
    assert main(["compare", "--scenario", str(path), "--controller", f"mine={fmus['controller']}",
                 "--out", str(tmp_path / "c"), "--fmu-dir", str(fmu_dir)]) == 2
    assert "3-DOF controller FMU" in capsys.readouterr().err


def test_the_6dof_contract_is_on_the_interface_page():
    from auvcosim.orchestrator.auv import controller_interface as ci

    text = (Path(__file__).resolve().parents[2] / ci.INTERFACE_DOC).read_text()
    block = text.split("<!-- ports6:begin -->\n")[1].split("<!-- ports6:end -->")[0]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in block.splitlines()[2:]]
    assert rows == [[f"`{p.name}`", p.causality, p.unit, p.peer, p.description] for p in ci.CONTROLLER6_PORTS]
    for use_observer in (False, True):
        ends = {c.end[1] for c in SPATIAL.connections(use_observer) if c.end[0] == "controller6"}
        assert ends == {p.name for p in ci.CONTROLLER6_PORTS if p.causality == "input"}


def test_a_sweep_over_seeds_of_the_6dof_scenario(fmu_dir, tmp_path):
    from auvcosim.orchestrator.auv.sweep import Engine, load_sweep, run_sweep

    spec = tmp_path / "seeds.toml"
    spec.write_text(f'base = "{_short(DIVE, tmp_path, 5.0).name}"\nseeds = [0, 1]\n')
    res = run_sweep(load_sweep(spec), engine=Engine.SERIAL, fmu_dir=fmu_dir, progress=False)
    assert [r["status"] for r in res.rows] == ["ok", "ok"]
    assert set(SPATIAL.index_names) <= set(res.columns)
    assert res.rows[0]["J_z"] != res.rows[1]["J_z"]                  # the seed changes the noise


def test_interop_rows_of_the_6dof_system(fmu_dir, tmp_path, capsys):
    """Every importer on the 6-DOF scenario, bit for bit with the reference of its semantics."""
    _need("fmu_manipulation_toolbox")
    path = _short(DIVE, tmp_path, 5.0)
    assert main(["interop", str(path), "--out", str(tmp_path / "io"), "--fmu-dir", str(fmu_dir)]) == 0
    rows = list(csv.DictReader(open(tmp_path / "io" / "interop.csv")))
    assert rows[0]["reference"] == "in-process loop"
    for r in rows:
        if r["status"] == "ok":
            assert r["steps"] == "10" and r["max_rel_diff"] in ("", "0"), r
        else:
            assert r["status"] == "skipped" and r["note"], r
    assert {"auv-cosim gauss-seidel", "auv-cosim jacobi", "one FMU (gauss-seidel) in fmpy"} <= {
        r["importer"] for r in rows if r["status"] == "ok"}


def test_build_fmus_scenario_builds_the_6dof_fmus_that_run_it_without_parameters(fmu_dir, tmp_path, capsys):
    path = _short(DIVE, tmp_path, 5.0)
    assert main(["build-fmus", "--scenario", str(path), "--out", str(tmp_path / "b")]) == 0
    built = {p.stem for p in (tmp_path / "b").glob("*.fmu")}
    assert built == set(SPATIAL.fmus)
    sc = load_scenario(path)
    system = scenario_system(sc, {n: tmp_path / "b" / f"{n}.fmu" for n in SPATIAL.fmus})
    bare = system.__class__(tuple(replace(c, parameters={}) for c in system.components), system.connections,
                            system.order)
    res = CoSimulation(bare).run(scenario_experiment(sc, bare))
    ref = run_closed_loop(sc.mission)
    assert res.status == "ok" and np.array_equal(res["plant6.z"], ref["z"])


@pytest.mark.parametrize("swap", [("plant", "plant6"), ("sensors", "sensors6"), ("guidance", "guidance6"),
                                  ("controller", "controller6")])
def test_an_fmu_of_the_other_dof_set_is_refused_before_the_first_step(swap, fmu_dir, tmp_path, capsys):
    """A 6-DOF FMU in the 3-DOF system and a 3-DOF FMU in the 6-DOF one: exit 2, nothing run, the mismatch
    named (the 3-DOF case used to run with exit 0: some variable names match)."""
    three, six = swap
    p3 = tmp_path / "three.toml"
    p3.write_text(f'[run]\nduration = 5.0\n[components.{three}]\nfmu = "{fmu_dir / (six + ".fmu")}"\n')
    assert main(["run", str(p3), "--out", str(tmp_path / "o3"), "--fmu-dir", str(fmu_dir)]) == 2
    err = capsys.readouterr().err
    assert f"is a 6-DOF {three} FMU" in err and "3-DOF system" in err and not (tmp_path / "o3" / "results.csv").exists()
    p6 = tmp_path / "six.toml"
    p6.write_text(f'[vehicle]\ndof = 6\n[run]\nduration = 5.0\n[components.{six}]\nfmu = "{fmu_dir / (three + ".fmu")}"\n')
    assert main(["run", str(p6), "--out", str(tmp_path / "o6"), "--fmu-dir", str(fmu_dir)]) == 2
    err = capsys.readouterr().err
    assert f"is a 3-DOF {three} FMU" in err and "6-DOF system" in err and not (tmp_path / "o6" / "results.csv").exists()


def test_the_default_systems_have_no_dof_problem(fmu_dir):
    fmus = {n: fmu_dir / f"{n}.fmu" for n in PLANAR.fmus + SPATIAL.fmus}
    for cfg in (MissionConfig(), Mission6Config()):
        lay = layout_of(cfg)
        system = scenario_system(replace(load_scenario(DIVE), mission=cfg, components={}), fmus)
        assert dof_problems(system, lay) == []


def test_6dof_scenario_keys_are_checked_all_at_once():
    text = """
[vehicle]
dof = 6
parameter_set = "paper"
plant = "true_vehicle"
initial_state = [0, 0, 0, 0, 0, 0]
[controller]
law = "lqr"
Lambda = [0.1, 0.1, 0.1]
Gamma = [1.0, 2.0]
[guidance]
waypoints = [[0, 0], [10, 0, 5]]
theta_max_deg = 90.0
[noise]
enabled = true
z = -1.0
phi_deg = "big"
[observer]
method = "magic"
[run]
duration = -5.0
"""
    with pytest.raises(ConfigurationError) as info:
        parse_scenario(tomllib.loads(text))
    text = str(info.value)
    for needle in ("[vehicle] plant = 'true_vehicle' is not one of ['appendix_a', 'healey_lienard']",
                   "[vehicle] initial_state has 6 entries, expected 12 (x, y, z, phi, theta, psi, u, v, w, p, q, r)",
                   "[controller] law = 'lqr'", "[controller] Lambda", "[guidance] waypoints has rows of 2 numbers",
                   "[guidance] theta_max", "[noise] bound_z", "[noise] phi_deg = 'big' must be",
                   "[observer] observer = 'magic' is not one of", "[run] duration = -5.0 s"):
        assert needle in text, (needle, text)
    assert len(info.value.problems) >= 10


def test_the_combination_of_set_and_plant_and_theta0_lengths_are_checked():
    bad = {"vehicle": {"dof": 6, "parameter_set": "paper", "plant": "healey_lienard"}}
    with pytest.raises(ConfigurationError, match=r"\[vehicle\] plant = 'healey_lienard' needs parameter_set"):
        parse_scenario(bad)
    with pytest.raises(ConfigurationError, match=r"\[controller\] theta0 has shape \(3,\), expected \(31,\)"):
        parse_scenario({"vehicle": {"dof": 6}, "controller": {"theta0": [1.0, 2.0, 3.0]}})
    with pytest.raises(ConfigurationError, match=r"\[controller\] Gamma has shape \(2,\)"):
        parse_scenario({"vehicle": {"dof": 6}, "controller": {"Gamma": [1.0, 2.0]}})
    with pytest.raises(ConfigurationError, match="dof = 4 is not one of"):
        parse_scenario({"vehicle": {"dof": 4}})


def test_a_3dof_file_means_what_it_meant_and_refuses_6dof_keys():
    three = parse_scenario({"guidance": {"u_c": 1.2}}).mission
    assert three == MissionConfig(u_c=1.2) and three.dof == 3
    with pytest.raises(ConfigurationError) as info:
        parse_scenario({"vehicle": {"plant": "healey_lienard"}, "noise": {"z": 0.1},
                        "guidance": {"waypoints": [[0, 0, 1], [10, 0, 2]]}, "components": {"plant6": {"fmu": "x"}}})
    text = str(info.value)
    assert "[vehicle] plant needs [vehicle] dof = 6" in text and "[noise] z needs [vehicle] dof = 6" in text
    assert "[guidance] waypoints has rows of 3 numbers, expected [x, y] (dof = 6 for [x, y, z])" in text
    assert "[components.plant6]: the AUV system has no component 'plant6'" in text


def test_6dof_scenario_values_reach_the_mission():
    sc = parse_scenario({"vehicle": {"dof": 6, "initial_state": [0, 0, 2, 0, 0, 0.5, 1, 0, 0, 0, 0, 0]},
                         "controller": {"law": "dcal", "adaptive": False, "K_d": 7000.0},
                         "guidance": {"waypoints": [[0, 0, 2], [50, 10, 8]], "theta_max_deg": 10.0},
                         "noise": {"enabled": True, "seed": 3, "z": 0.2, "q_deg_s": 0.5, "added": False},
                         "observer": {"method": "kalman", "use": True}, "run": {"duration": 20.0}})
    m = sc.mission
    assert m.dof == 6 and m.initial_state[2] == 2.0 and m.waypoints[1] == (50.0, 10.0, 8.0)
    assert m.theta_max == pytest.approx(np.radians(10.0)) and m.controller.law.value == "dcal"
    assert m.controller.Lambda == Mission6Config().controller.Lambda      # the 6-DOF mission's gains kept
    assert m.sensors.bound_z == 0.2 and m.sensors.bound_q == pytest.approx(np.radians(0.5))
    assert not m.sensors.enable_added and m.sensors.planar.seed == 3 and m.sensors.planar.noise_enabled
    assert m.use_observer and m.observer.value == "kalman" and m.duration == 20.0


def test_the_fmu_gets_the_gains_as_given_and_equals_the_in_process_loop(fmu_dir):
    """The 6-DOF controller FMU derives the masked Lambda, K_p from the gains as given (the builder no longer
    re-derives them): a DCAL mission with K_d alone given and non-default Lambda on velocity rows equals
    the in-process loop bit for bit."""
    base = Mission6Config(duration=SHORT)
    c = replace(base.controller, law="dcal", adaptive=False, K_d=(6000.0,) * 6,
                Lambda=(0.7, 0.9, 0.3, 0.1, 0.3, 0.1))
    cfg = replace(base, controller=c)
    a = run_closed_loop(cfg)
    b, raw = run_cosim(cfg, {n: fmu_dir / f"{n}.fmu" for n in SPATIAL.fmus})
    assert raw.status == "ok"
    for n in a.signals:
        assert np.array_equal(a[n], b[n]), n
