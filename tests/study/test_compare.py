"""auv-cosim compare and the controller interface: built-in cases, foreign FMUs (plain pythonfmu, no
InterfaceSlave), refusal of misfits before anything runs, seeds and confidence intervals, the pool."""
import csv
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import t as student

from auvcosim.orchestrator.auv import controller_interface as ci
from auvcosim.orchestrator.auv.auv_system import connections
from auvcosim.orchestrator.study.compare import (BUILTIN, CompareConfig, ControllerSpec, compare, compare_command,
                                           run_compare_task, build_tasks)
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.master import read_interface

ROOT = Path(__file__).resolve().parents[2]
PLAIN = Path(__file__).resolve().parents[1] / "auv" / "plain_controller"


@pytest.fixture(scope="module")
def plain_fmus(tmp_path_factory):
    """{name: path} of the plain pythonfmu controllers, built with pythonfmu's own builder."""
    from pythonfmu.builder import FmuBuilder

    out = tmp_path_factory.mktemp("plain")
    return {name: Path(FmuBuilder.build_FMU(PLAIN / f"{name}.py", dest=out)) for name in ("plain_pd", "plain_crash")}


def _read_csv(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    return rows[0], {r[0]: r[1:] for r in rows[1:]}


def test_the_contract_is_what_the_auv_system_connects():
    for use_observer in (False, True):
        conns = connections(use_observer)
        assert sorted(c.end[1] for c in conns if c.end[0] == "controller") == sorted(ci.INPUT_NAMES)
        assert sorted(c.start[1] for c in conns if c.start[0] == "controller") == sorted(ci.OUTPUT_NAMES)
        for port in ci.CONTROLLER_PORTS:
            ends = [f"{c.start[0]}.{c.start[1]}" if port.causality == "input" else f"{c.end[0]}.{c.end[1]}"
                    for c in conns if ("controller", port.name) in (c.start, c.end)]
            assert len(ends) == 1 and ends[0] in port.peer.split(" or "), (port, ends)


def test_the_interface_page_shows_the_contract():
    text = (ROOT / ci.INTERFACE_DOC).read_text()
    block = text.split("<!-- ports:begin -->\n")[1].split("<!-- ports:end -->")[0]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in block.splitlines()[2:]]
    assert rows == [[f"`{p.name}`", p.causality, p.unit, p.peer, p.description] for p in ci.CONTROLLER_PORTS]


def test_the_project_controller_fmu_fits_the_contract_with_its_units(built_fmus):
    assert ci.controller_problems(built_fmus["controller"], built_fmus) == []
    _, variables = read_interface(built_fmus["controller"])
    for port in ci.CONTROLLER_PORTS:
        assert variables[port.name].causality == port.causality
        assert ci._unit(variables[port.name]) == port.unit, port.name


def test_controller_names_and_configuration_problems_are_all_reported():
    assert ControllerSpec.parse("pd").case is BUILTIN["pd"]
    assert ControllerSpec.parse("mine=a/b.fmu") == ControllerSpec("mine", fmu="a/b.fmu")
    assert set(BUILTIN) == {"asb_adaptive", "asb_perfect", "dcal_adaptive", "dcal_perfect", "pd"}
    with pytest.raises(ConfigurationError, match="not a built-in controller"):
        ControllerSpec.parse("lqr")
    with pytest.raises(ConfigurationError, match="LABEL=path"):
        ControllerSpec.parse("bad label=x.fmu")
    with pytest.raises(ConfigurationError) as exc:
        CompareConfig(("pd", "pd"), seeds=3, duration=-1.0)
    text = str(exc.value)
    assert "['pd'] are given more than once" in text and "without noise" in text and "duration = -1.0" in text


def test_a_misfit_fmu_is_refused_before_anything_runs_with_every_mismatch(built_fmus, tmp_path):
    # the plant offered as a controller: no controller input exists, tau_* are inputs, not outputs
    plant = built_fmus["plant"]
    # a copy of the tutorial's controller with a wrong unit on tau_N and without the u_m input
    src = tmp_path / "bad_units"
    shutil.copytree(ROOT / "docs" / "examples" / "pid_controller", src)
    code = (src / "slave.py").read_text()
    code = code.replace('(("tau_X", "N"), ("tau_Y", "N"), ("tau_N", "N.m"))', '(("tau_X", "N"), ("tau_Y", "N"), ("tau_N", "N"))')
    code = code.replace('("u_m", "m/s"), ', "").replace("self.u_m - self.u_d", "0.0")
    (src / "slave.py").write_text(code)
    from auvcosim.fmus.build import build_fmu

    bad = build_fmu(src, tmp_path)
    cfg = CompareConfig(("pd", f"plantfmu={plant}", f"units={bad}", f"nofile={tmp_path / 'missing.fmu'}"))
    with pytest.raises(ConfigurationError) as exc:
        build_tasks(cfg, built_fmus)
    problems = exc.value.problems
    for name in ci.INPUT_NAMES:
        assert any(p.startswith("plantfmu:") and f"controller.{name}" in p and "has no variable" in p
                   for p in problems), name
    for name in ci.OUTPUT_NAMES:
        assert any(p.startswith("plantfmu:") and f"controller.{name}" in p and "'input', expected 'output'" in p
                   for p in problems), name
    assert "units: tau_N has unit 'N', the interface needs 'N.m'" in problems
    assert any(p.startswith("units:") and "controller.u_m" in p and "has no variable" in p for p in problems)
    assert not any(p.startswith("units:") and "tau_X" in p for p in problems)
    assert any(p.startswith("nofile:") and "does not exist" in p for p in problems)
    assert problems[-1].endswith(ci.INTERFACE_DOC)


def test_a_plain_pythonfmu_controller_runs_and_equals_the_builtin_pd(built_fmus, plain_fmus, tmp_path):
    """The interface, not InterfaceSlave, is the contract: a controller written with pythonfmu alone (the
    same PD law) gives the built-in pd's indices to the last bit; with noise, seed by seed."""
    cfg = CompareConfig(("pd", f"plain={plain_fmus['plain_pd']}"), noise=True, seeds=3, duration=40.0, workers=2)
    res = compare(cfg, tmp_path, fmu_dir=built_fmus["plant"].parent)
    assert not res.failed
    by = {(r["label"], r["seed"]): r for r in res.rows}
    for seed in range(3):
        for name in ("J_uv", "J_r", "J_psi", "J_tau"):
            assert by[("plain", seed)][name] == by[("pd", seed)][name]
    assert by[("pd", 0)]["J_uv"] != by[("pd", 1)]["J_uv"]           # the seeds really differ
    head, rows = _read_csv(tmp_path / "compare.csv")
    assert head == ["index", "pd mean", "pd ci95", "plain mean", "plain ci95"]
    vals = np.array([by[("pd", s)]["J_r"] for s in range(3)])
    assert float(rows["J_r"][0]) == pytest.approx(vals.mean(), rel=1e-14)
    half = student.ppf(0.975, 2) * vals.std(ddof=1) / math.sqrt(3)
    assert float(rows["J_r"][1]) == pytest.approx(half, rel=1e-12)
    for f in ("compare.md", "compare_errors.png", "compare_tau.png"):
        assert (tmp_path / f).stat().st_size > 0
    md = (tmp_path / "compare.md").read_text()
    assert "| plain | FMU" in md and "±" in md


def test_a_raw_pythonfmu_fmu_fails_only_the_initial_unknowns_check(plain_fmus):
    """As docs/controller-interface.md says: pythonfmu 0.7.0 leaves ModelStructure/InitialUnknowns empty."""
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(plain_fmus["plain_pd"]))
    assert len(problems) == 1 and "InitialUnknowns" in problems[0] and "tau_X" in problems[0]


def test_a_dying_worker_costs_only_its_run(built_fmus, plain_fmus, tmp_path):
    cfg = CompareConfig(("dcal_perfect", f"crash={plain_fmus['plain_crash']}", "pd"), duration=20.0, workers=2)
    res = compare(cfg, tmp_path, fmu_dir=built_fmus["plant"].parent)
    status = {r["label"]: r["status"] for r in res.rows}
    assert status == {"dcal_perfect": "ok", "crash": "worker-died", "pd": "ok"}
    assert "exit code 7" in next(r["error"] for r in res.rows if r["label"] == "crash")
    _, rows = _read_csv(tmp_path / "compare.csv")
    assert rows["J_uv"][1] == "1 worker-died" and float(rows["J_uv"][0]) > 0
    assert "crash (seed None): worker-died" in (tmp_path / "compare.md").read_text()


def test_builtin_cases_through_compare_equal_run_cosim(built_fmus):
    """A built-in column is the case run by the reproduction's machinery (same system, same indices)."""
    from dataclasses import replace

    from auvcosim.orchestrator.auv.auv_system import run_cosim
    from auvcosim.orchestrator.auv.mission import ControllerCase
    from auvcosim.orchestrator.study.reproduce import paper_scenario

    cfg = CompareConfig(("asb_adaptive", "pd"), duration=30.0)
    tasks = build_tasks(cfg, built_fmus)
    for task, case in zip(tasks, (ControllerCase.ASB_ADAPTIVE, ControllerCase.PD)):
        row = run_compare_task(task)
        ref, _ = run_cosim(replace(paper_scenario(), duration=30.0).with_case(case), built_fmus)
        assert {k: row[k] for k in ref.indices} == ref.indices


def test_cli_compare_exit_status_and_table(built_fmus, tmp_path, capsys):
    import argparse

    from auvcosim.orchestrator.study.compare import add_compare_arguments

    parser = argparse.ArgumentParser()
    add_compare_arguments(parser)
    args = parser.parse_args(["--controller", "dcal_adaptive", "--controller", "pd", "--duration", "10",
                              "--out", str(tmp_path), "--fmu-dir", str(built_fmus["plant"].parent), "--workers", "1"])
    assert compare_command(args) == 0
    out = capsys.readouterr().out
    assert re.search(r"^J_uv\s+\S+\s+\S+$", out, re.M) and "2 runs" in out
    bad = parser.parse_args(["--controller", "x=nope.fmu", "--out", str(tmp_path / "b"),
                             "--fmu-dir", str(built_fmus["plant"].parent)])
    assert compare_command(bad) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()        # refused before anything ran or was written


def test_a_scenario_file_with_its_own_noise_and_seeds(built_fmus):
    from auvcosim.orchestrator.auv.scenario import parse_scenario

    sc = parse_scenario({"noise": {"enabled": True, "seed": 9}, "run": {"duration": 20.0}})
    one = build_tasks(CompareConfig(("pd",), sc), built_fmus)
    assert [t.seed for t in one] == [None]                            # the scenario as it is: its seed 9
    many = build_tasks(CompareConfig(("pd", "dcal_perfect"), sc, seeds=2), built_fmus)
    assert [(t.label, t.seed) for t in many] == [("pd", 0), ("pd", 1), ("dcal_perfect", 0), ("dcal_perfect", 1)]
    rows = [run_compare_task(t) for t in many[:2]]
    assert rows[0]["J_uv"] != rows[1]["J_uv"]
    assert build_tasks(CompareConfig(("pd",), sc, duration=10.0), built_fmus)[0].experiment.stop_time == 10.0
    swapped = parse_scenario({"components": {"controller": {"fmu": str(built_fmus["controller"])}}})
    with pytest.raises(ConfigurationError, match="compare chooses the controllers itself"):
        CompareConfig(("pd",), swapped)
