"""Run a scenario through the five FMUs and write its results: the engine behind ``auv-cosim run``."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from auvcosim.orchestrator.auv.plots import plot_mission
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.master import CosimResult, CoSimulation, Experiment, System
from auvcosim.orchestrator.cosim.watchdog import run_watched

from .auv_system import SIGNAL_MAP, auv_system, ensure_fmus, signals_and_indices
from .closed_loop import SIGNALS
from .scenario import Scenario


@dataclass
class RunOutput:
    result: CosimResult
    indices: dict
    files: list


def scenario_system(sc: Scenario, fmus: dict) -> System:
    """The AUV system of ``sc`` with its component swaps applied."""
    system = auv_system(sc.mission, fmus)
    for name, (fmu, params) in sc.components.items():
        if name not in {c.name for c in system.components}:
            raise ConfigurationError(f"[components.{name}]: the AUV system has no component {name!r} "
                                     f"(it has {[c.name for c in system.components]})", "scenario")
        system = system.replace_component(name, fmu, params)
    return system


def scenario_experiment(sc: Scenario, **extra) -> Experiment:
    record = sc.record if sc.record is not None else tuple(SIGNAL_MAP[n] for n in SIGNALS[1:])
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
    exp = scenario_experiment(sc, **experiment)
    if step_timeout is not None:
        res = run_watched(system, exp, step_timeout, progress=progress)
    else:
        res = CoSimulation(system).run(exp, progress=progress)
    sig, indices = signals_and_indices(res)
    have_all = len(sig) == len(SIGNALS)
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
        if plots and have_all and len(res.time) > 1:
            files += plot_mission(sig, sc.mission.waypoints, out, f"{sc.name} ({exp.algorithm.value})")
    return RunOutput(res, indices, files)
