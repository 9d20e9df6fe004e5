"""Sweeps: the same table whatever the engine and the number of workers; failures and dead workers
are reported by their parameters and the other runs are kept."""
import math
from pathlib import Path

import pytest

from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.auv.sweep import Engine, load_sweep, parse_sweep, run_sweep, sweep_main

SPEC = """
name = "short"
seeds = [3, 4]
[grid]
"controller.Gamma" = [10.0, 100.0]
"run.bounds" = [{}, {"plant.x" = 0.5}]
[controller]
law = "dcal"
[run]
duration = 20.0
"""


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "short.toml"
    path.write_text(SPEC)
    return load_sweep(path)


@pytest.fixture(scope="module")
def serial(spec, built_fmus):
    return run_sweep(spec, engine=Engine.SERIAL, fmu_dir=_dir(built_fmus), progress=False)


def _dir(fmus):
    return next(iter(fmus.values())).parent


def test_spec_expands_to_the_grid_times_the_seeds(spec):
    runs = spec.runs()
    assert len(runs) == 8
    assert spec.columns == ("controller.Gamma", "run.bounds", "noise.seed")
    assert [r.params["noise.seed"] for r in runs[:2]] == [3, 4]          # seeds vary fastest
    assert runs[2].params == {"controller.Gamma": 10.0, "run.bounds": {"plant.x": 0.5}, "noise.seed": 3}
    assert runs[5].scenario["controller"] == {"law": "dcal", "Gamma": 100.0}
    assert runs[0].scenario["noise"] == {"seed": 3, "enabled": True}   # a seed switches the noise on


def test_bad_spec_lists_every_problem():
    with pytest.raises(ConfigurationError) as err:
        parse_sweep({"seeds": [1, -2], "n_seeds": 3, "grid": {"controller.Gamma": []}})
    text = str(err.value)
    assert "not both" in text and "must be a non-empty list of values" in text


def test_serial_table_has_indices_status_and_the_diverging_runs(serial, spec):
    assert serial.columns[:4] == ("index", "controller.Gamma", "run.bounds", "noise.seed")
    assert serial.columns[4:] == ("J_uv", "J_r", "J_psi", "J_tau", "status", "error")
    by_status = {}
    for row in serial.rows:
        by_status.setdefault(row["status"], []).append(row)
    # the runs with the 0.5 m bound on x diverge (the vehicle heads for x = 100 m); the others finish
    assert len(by_status["ok"]) == 4 and len(by_status["diverged"]) == 4
    for row in by_status["diverged"]:
        assert row["run.bounds"] == {"plant.x": 0.5} and "exceeds its bound" in row["error"]
        assert "J_uv" not in row
    for row in by_status["ok"]:
        assert all(math.isfinite(row[k]) for k in ("J_uv", "J_r", "J_psi", "J_tau"))
    # noise seeds matter: the two seeds of one grid point give different indices
    ok = [r for r in serial.rows if r["status"] == "ok"]
    assert ok[0]["J_psi"] != ok[1]["J_psi"]


@pytest.mark.parametrize("workers", [1, 2])
def test_local_pool_gives_the_serial_table_bit_for_bit(serial, spec, built_fmus, workers):
    res = run_sweep(spec, engine=Engine.POOL, workers=workers, fmu_dir=_dir(built_fmus), progress=False)
    assert res.workers == workers
    assert res.to_csv() == serial.to_csv()


def test_dask_cluster_gives_the_serial_table_bit_for_bit(serial, spec, built_fmus):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        res = run_sweep(spec, scheduler=cluster.scheduler_address, fmu_dir=_dir(built_fmus), progress=False)
    assert res.engine == "dask"
    assert res.to_csv() == serial.to_csv()


def test_invalid_run_is_reported_and_the_others_run(built_fmus):
    spec = parse_sweep({"grid": {"vehicle.parameter_set": ["paper", "no_such_set"]}, "run": {"duration": 5.0}})
    res = run_sweep(spec, engine=Engine.SERIAL, fmu_dir=_dir(built_fmus), progress=False)
    assert [r["status"] for r in res.rows] == ["ok", "invalid"]
    assert res.rows[1]["vehicle.parameter_set"] == "no_such_set" and "no_such_set" in res.rows[1]["error"]


def test_run_raising_in_the_worker_is_reported_with_its_parameters(built_fmus, tmp_path):
    bogus = tmp_path / "bogus.fmu"
    bogus.write_text("not a zip file")
    spec = parse_sweep({"grid": {"components.plant": [{"fmu": str(built_fmus["plant"])}, {"fmu": str(bogus)}]},
                        "run": {"duration": 5.0}})
    res = run_sweep(spec, engine=Engine.POOL, workers=2, fmu_dir=_dir(built_fmus), progress=False)
    assert [r["status"] for r in res.rows] == ["ok", "failed"]
    assert "not a valid zip file" in res.rows[1]["error"]
    assert res.rows[1]["components.plant"] == {"fmu": str(bogus)}


def test_dead_worker_is_reported_and_the_other_runs_are_kept(spec, serial, built_fmus):
    res = run_sweep(spec, engine=Engine.POOL, workers=2, fmu_dir=_dir(built_fmus), progress=False, _exit_on=(1,))
    assert res.rows[1]["status"] == "worker-died" and "exit code 3" in res.rows[1]["error"]
    assert res.rows[1]["noise.seed"] == 4 and res.rows[1]["controller.Gamma"] == 10.0
    keep = [i for i in range(8) if i != 1]
    assert [res.rows[i] for i in keep] == [serial.rows[i] for i in keep]


def test_dead_worker_on_dask_is_reported(spec, serial, built_fmus):
    distributed = pytest.importorskip("distributed")
    import dask

    small = parse_sweep({"seeds": [3, 4, 5], "run": {"duration": 5.0}})
    ref = run_sweep(small, engine=Engine.SERIAL, fmu_dir=_dir(built_fmus), progress=False)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as cluster:
            res = run_sweep(small, scheduler=cluster.scheduler_address, fmu_dir=_dir(built_fmus),
                            progress=False, _exit_on=(0,))
    assert res.rows[0]["status"] == "worker-died" and res.rows[0]["noise.seed"] == 3
    assert res.rows[1:] == ref.rows[1:]


def test_cli_entry_writes_the_table(spec, serial, built_fmus, tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(SPEC)
    out = tmp_path / "table.csv"
    code = sweep_main([str(path), "--serial", "--out", str(out), "--fmu-dir", str(_dir(built_fmus)),
                       "--no-progress"])
    assert code == 1                     # some runs diverged on purpose
    assert out.read_text() == serial.to_csv()
    assert "diverged" in capsys.readouterr().err


def test_fmu_folders_go_to_the_end_of_sys_path_before_a_child_starts(tmp_path, monkeypatch):
    import sys

    from auvcosim.orchestrator.cosim.master import fmu_paths_last

    fmu_resources = tmp_path / "resources"
    fmu_resources.mkdir()
    (fmu_resources / "slavemodule.txt").write_text("slave\n")
    from pathlib import Path

    clean = [p for p in sys.path if not (Path(p) / "slavemodule.txt").is_file()]   # other tests' FMUs
    monkeypatch.setattr(sys, "path", [str(fmu_resources)] + clean)
    others = sys.path[1:]
    fmu_paths_last()
    assert sys.path == others + [str(fmu_resources)]


def test_a_grid_over_a_link_key_sets_that_link(tmp_path):
    from auvcosim.orchestrator.auv.scenario import parse_scenario

    path = tmp_path / "links.toml"
    path.write_text('[grid]\n"link.command.delay_steps" = [0, 2]\n[link.command]\nfrom = "controller"\nto = "plant"\n')
    runs = load_sweep(path).runs()
    assert [r.scenario["link"]["command"]["delay_steps"] for r in runs] == [0, 2]
    assert parse_scenario(runs[0].scenario).links == ()
    (link,) = parse_scenario(runs[1].scenario).links
    assert (link.source, link.destination, link.effect.delay_steps) == (("controller",), ("plant",), 2)


_WORKER = """
import pickle, sys
import auvcosim.orchestrator.cosim.pool                      # what a pool worker imports first
from auvcosim.orchestrator.auv.sweep_task import run_task   # ... and the task's module
out = run_task(pickle.loads(sys.stdin.buffer.read()))
loaded = sorted(m for m in sys.modules if m.startswith(("auvcosim.models", "auvcosim.orchestrator.auv.mission",
                "auvcosim.orchestrator.auv.scenario", "auvcosim.orchestrator.study", "scipy", "matplotlib", "dask")))
sys.stdout.buffer.write(pickle.dumps((out["status"], sorted(out.get("signals", {})), loaded)))
"""


def test_a_worker_runs_its_task_without_the_mission_layer_or_the_models(built_fmus):
    """A sweep builds each run's system itself; the process that runs it (a pool or Dask worker) imports the
    co-simulation core, not the mission layer, the models, scipy or matplotlib, and sends back the index
    signals, from which the sweep computes the indices."""
    import pickle
    import subprocess
    import sys

    from auvcosim.orchestrator.auv.auv_system import index_columns
    from auvcosim.orchestrator.auv.runner import scenario_experiment, scenario_system
    from auvcosim.orchestrator.auv.scenario import parse_scenario
    from auvcosim.orchestrator.auv.sweep_task import SweepTask

    sc = parse_scenario({"name": "w", "run": {"duration": 5.0}, "noise": {"enabled": True, "seed": 3}})
    system = scenario_system(sc, {k: str(v) for k, v in built_fmus.items()})
    task = SweepTask(0, system, scenario_experiment(sc, system), index_columns(sc.mission),
                     {k: str(v) for k, v in built_fmus.items()})
    proc = subprocess.run([sys.executable, "-c", _WORKER], input=pickle.dumps(task), capture_output=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    status, signals, loaded = pickle.loads(proc.stdout)
    assert status == "ok"
    assert signals == sorted(["t", *index_columns(sc.mission)])
    assert loaded == []


def test_a_worker_that_cannot_see_the_fmus_runs_its_own_build(built_fmus, tmp_path, monkeypatch):
    """A remote Dask worker does not see the sweep's FMU folder: the task's project FMUs are replaced by the
    worker's private build (here a copy, standing in for ensure_fmus) and the run gives the same signals."""
    import shutil
    from dataclasses import replace

    import numpy as np

    from auvcosim.orchestrator.auv import auv_system, sweep_task
    from auvcosim.orchestrator.auv.runner import scenario_experiment, scenario_system
    from auvcosim.orchestrator.auv.scenario import parse_scenario

    sc = parse_scenario({"name": "w", "run": {"duration": 3.0}, "noise": {"enabled": True, "seed": 5}})
    here = {k: str(v) for k, v in built_fmus.items()}
    system = scenario_system(sc, here)
    columns = auv_system.index_columns(sc.mission)
    seen = sweep_task.run_task(sweep_task.SweepTask(0, system, scenario_experiment(sc, system), columns, here))
    gone = {k: str(tmp_path / "elsewhere" / Path(v).name) for k, v in here.items()}   # the sweep's paths there
    name_of = {v: k for k, v in here.items()}
    remote = replace(system, components=tuple(replace(c, fmu=gone[name_of[str(c.fmu)]]) for c in system.components))
    private = tmp_path / "private"
    private.mkdir()
    copies = {k: shutil.copy(v, private / Path(v).name) for k, v in here.items()}
    monkeypatch.setattr(auv_system, "ensure_fmus", lambda fmu_dir=None, **kw: copies)
    monkeypatch.setattr(sweep_task, "_WORKER_FMUS", {})
    out = sweep_task.run_task(sweep_task.SweepTask(1, remote, scenario_experiment(sc, system), columns, gone))
    assert out["status"] == "ok", out["error"]
    assert sorted(out["signals"]) == sorted(seen["signals"])
    for name, values in seen["signals"].items():
        np.testing.assert_array_equal(out["signals"][name], values)
