"""Run a scenario through the five FMUs and write its results: the engine behind ``auv-cosim run``."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from auvcosim.orchestrator.auv.plots import plot_mission
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.master import CosimResult, CoSimulation, Experiment, System, read_interface
from auvcosim.orchestrator.cosim.watchdog import run_watched

from .auv_system import SIGNAL_MAP, auv_system, ensure_fmus, signals_and_indices
from .closed_loop import INDEX_SIGNALS, SIGNALS
from .scenario import Scenario


@dataclass
class RunOutput:
    result: CosimResult
    indices: dict
    files: list


def _declared(fmu) -> dict | None:
    """{name: variable} of an FMU file, or None if it cannot be read (the master reports that)."""
    try:
        return read_interface(fmu)[1]
    except Exception:  # noqa: BLE001 -- a missing or broken FMU is reported by the master's checks
        return None


def scenario_system(sc: Scenario, fmus: dict) -> System:
    """The AUV system of ``sc`` with its component swaps applied.

    A swapped component without ``parameters`` keeps those of the system's parameters that its FMU
    declares as parameters (a modified copy of a project FMU gets the scenario's values; a foreign
    FMU, e.g. a controller of your own, runs on its own start values)."""
    system = auv_system(sc.mission, fmus)
    for name, (fmu, params) in sc.components.items():
        if name not in {c.name for c in system.components}:
            raise ConfigurationError(f"[components.{name}]: the AUV system has no component {name!r} "
                                     f"(it has {[c.name for c in system.components]})", "scenario")
        if params is None:
            declared = _declared(fmu)
            if declared is not None:
                params = {k: v for k, v in system.component(name).parameters.items()
                          if k in declared and declared[k].causality == "parameter"}
        system = system.replace_component(name, fmu, params)
    return system


def scenario_experiment(sc: Scenario, system: System | None = None, **extra) -> Experiment:
    """The experiment of ``sc``. Without a ``[run] record`` list the mission signals are recorded -- with
    ``system`` given, those its FMUs declare (a swapped-in controller of your own has no theta_hat)."""
    record = sc.record
    if record is None:
        record = tuple(SIGNAL_MAP[n] for n in SIGNALS[1:])
        if system is not None:
            declared = {c.name: _declared(c.fmu) for c in system.components}
            record = tuple((i, v) for i, v in record if declared.get(i) is None or v in declared[i])
    return Experiment(stop_time=sc.mission.duration, step_size=sc.mission.step, algorithm=sc.algorithm,
                      record=record, bounds=dict(sc.bounds), logging_on=True, **extra)


def run_scenario(sc: Scenario, out_dir=None, fmu_dir=None, progress=None, plots: bool = True,
                 step_timeout: float | None = None, fmi: int = 2, **experiment) -> RunOutput:
    """Run ``sc``; when ``out_dir`` is given write results.csv, indices.json and the plots there.

    With ``step_timeout`` (s) the FMUs run in a watched child process that is killed when one FMI
    call takes longer (status 'timeout'). Results recorded before a failure are written too; the
    caller inspects ``result.status``.
    """
    fmus = ensure_fmus(fmu_dir, fmi=fmi)
    system = scenario_system(sc, fmus)
    exp = scenario_experiment(sc, system, **experiment)
    if step_timeout is not None:
        res = run_watched(system, exp, step_timeout, progress=progress)
    else:
        res = CoSimulation(system).run(exp, progress=progress)
    sig, indices = signals_and_indices(res)
    files = []
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        files.append(res.write_csv(out / "results.csv"))
        meta = {"scenario": sc.name, "status": res.status, "algorithm": exp.algorithm.value,
                "parameter_set": sc.mission.parameter_set, "samples": max(len(res.time) - 1, 0),
                "indices": indices, "wall_time_s": res.wall_time,
                "error": str(res.error) if res.error else None}
        (out / "indices.json").write_text(json.dumps(meta, indent=2))
        files.append(out / "indices.json")
        if plots and len(res.time) > 1 and all(n in sig for n in INDEX_SIGNALS + ("x", "y")):
            files += plot_mission(sig, sc.mission.waypoints, out, f"{sc.name} ({exp.algorithm.value})")
    return RunOutput(res, indices, files)
