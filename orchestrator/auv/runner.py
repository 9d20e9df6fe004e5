"""Run a scenario (either DOF set) through its five FMUs and write its results: the engine behind
``auv-cosim run``."""
from __future__ import annotations

import json
from dataclasses import dataclass

from auvcosim.orchestrator.cosim.errors import ConfigurationError, OutputError
from auvcosim.orchestrator.cosim.formats import require, write_html, write_mat
from auvcosim.orchestrator.cosim.master import CosimResult, CoSimulation, Experiment, System, read_interface
from auvcosim.orchestrator.cosim.output import OutputDir
from auvcosim.orchestrator.cosim.proxyfmu import Placement, run_ecos
from auvcosim.orchestrator.cosim.watchdog import run_watched

from .auv_system import auv_system, check_dof, ensure_fmus, signals_and_indices
from .layout import layout_of
from .plots import plot_mission, plot_mission6
from .exports import mat_extra
from .scenario import Scenario, apply_links

#: result formats beside results.csv that ``run_scenario(formats=...)`` writes: format -> file name
FORMATS = {"mat": "results.mat", "html": "results.html"}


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
    FMU, e.g. a controller of your own, runs on its own start values). An FMU of the other DOF set is
    refused (:func:`.auv_system.check_dof`)."""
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
    check_dof(system, layout_of(sc.mission), set(sc.components))
    _check_waypoint_capacity(sc, system)
    return apply_links(system, sc.links)


def _check_waypoint_capacity(sc: Scenario, system: System) -> None:
    """The guidance FMU holds at most ``n_waypoints``' declared maximum way-points (32 for ours)."""
    try:
        comp = system.component(layout_of(sc.mission).instance("guidance"))
    except KeyError:
        return
    n = len(sc.mission.waypoints)
    try:
        _, variables = read_interface(comp.fmu)
    except Exception:  # noqa: BLE001 -- an unreadable FMU is reported by the master's checks
        return
    v = variables.get("n_waypoints")
    cap = getattr(v, "max", None) if v is not None else None
    try:
        cap = int(cap) if cap is not None else None
    except (TypeError, ValueError):
        cap = None
    if cap is not None and n > cap:
        raise ConfigurationError(f"[guidance] waypoints has {n} way-points; the guidance FMU {comp.fmu!r} "
                                 f"holds at most {cap} (its n_waypoints maximum)", "scenario")


def scenario_experiment(sc: Scenario, system: System | None = None, **extra) -> Experiment:
    """The experiment of ``sc``. Without a ``[run] record`` list the mission signals are recorded -- with
    ``system`` given, those its FMUs declare (a swapped-in controller of your own has no theta_hat)."""
    record = sc.record
    if record is None:
        record = layout_of(sc.mission).record(sc.mission.n_theta)
        if system is not None:
            declared = {c.name: _declared(c.fmu) for c in system.components}
            record = tuple((i, v) for i, v in record if declared.get(i) is None or v in declared[i])
    return Experiment(stop_time=sc.mission.duration, step_size=sc.mission.step, algorithm=sc.algorithm,
                      record=record, bounds=dict(sc.bounds), logging_on=True, **extra)


def _simulate(system, exp, progress, step_timeout, ecos: Placement | None = None, name: str = "run"):
    if ecos is not None:
        return run_ecos(system, exp, ecos, parameter_set=name, step_timeout=step_timeout, progress=progress)
    if step_timeout is not None:
        return run_watched(system, exp, step_timeout, progress=progress)
    return CoSimulation(system).run(exp, progress=progress)


def realtime_record(rt) -> dict:
    """The real-time figures of a paced run as indices.json holds them (seconds, counts)."""
    return {"factor": rt.factor, "deadline_misses": rt.deadline_misses, "max_lateness_s": rt.max_lateness,
            "step_time_mean_s": rt.step_time_mean, "step_time_std_s": rt.step_time_std,
            "step_time_max_s": rt.step_time_max}


def csv_bytes_estimate(exp: Experiment) -> int:
    """An upper estimate of results.csv's size: rows x columns x 25 bytes (a 17-digit repr and a comma)."""
    cols = 1 + (len(exp.record) if exp.record is not None else 64)
    return (exp.n_steps + 1) * cols * 25


def run_scenario(sc: Scenario, out_dir=None, fmu_dir=None, progress=None, plots: bool = True,
                 step_timeout: float | None = None, fmi: int = 2, ecos: Placement | None = None,
                 formats: tuple = (), **experiment) -> RunOutput:
    """Run ``sc``; when ``out_dir`` is given write results.csv, indices.json and the plots there, and for
    each of ``formats``: ``"mat"`` results.mat (MATLAB), ``"html"`` results.html (interactive, offline; needs
    plotly) -- see :mod:`..cosim.formats` and :mod:`.exports`.

    With ``step_timeout`` (s) the FMUs run in a watched child process that is killed when one FMI
    call takes longer (status 'timeout'). Results recorded before a failure are written too; the
    caller inspects ``result.status``. With ``ecos`` (a :class:`Placement`) the scenario's SSP runs in
    ecos, each block in-process, in its own process or on a booter (:mod:`..cosim.proxyfmu`); the step
    timeout then bounds one communication step.

    ``out_dir`` is checked before anything runs (see :mod:`..cosim.output`): a file there, a folder
    that cannot be created or written, or too little free space for the estimated results is a
    ConfigurationError; another run writing into the same folder is refused (a lock held for the
    whole run). The files are written into a staging folder inside ``out_dir`` and moved into place
    only when all are complete, so a failure while writing (OutputError) leaves the previous results
    as they were.
    """
    unknown = sorted(set(formats) - set(FORMATS))
    if unknown:
        raise ConfigurationError(f"unknown result formats {unknown} (known: {', '.join(FORMATS)})", "output")
    if formats and out_dir is None:
        raise ConfigurationError(f"the {', '.join(formats)} results need an output folder (--out DIR)", "output")
    if "html" in formats:
        require("plotly", "--html")
    if out_dir is None:
        system = scenario_system(sc, ensure_fmus(fmu_dir, fmi=fmi))
        res = _simulate(system, scenario_experiment(sc, system, **experiment), progress, step_timeout, ecos, sc.name)
        return RunOutput(res, signals_and_indices(res, sc.mission)[1], [])
    with OutputDir(out_dir, need_bytes=csv_bytes_estimate(scenario_experiment(sc, **experiment))) as out:
        system = scenario_system(sc, ensure_fmus(fmu_dir, fmi=fmi))
        exp = scenario_experiment(sc, system, **experiment)
        res = _simulate(system, exp, progress, step_timeout, ecos, sc.name)
        sig, indices = signals_and_indices(res, sc.mission)
        out.write("results.csv", res.write_csv)
        meta = {"scenario": sc.name, "status": res.status, "algorithm": exp.algorithm.value,
                **({"dof": 6, "plant": sc.mission.plant.value} if sc.mission.dof == 6 else {}),
                "parameter_set": sc.mission.parameter_set, "samples": max(len(res.time) - 1, 0),
                "indices": indices, "wall_time_s": res.wall_time,
                "error": str(res.error) if res.error else None}
        if res.stopped_by:
            meta["stopped_by"] = res.stopped_by
        if ecos is not None:
            meta["engine"], meta["placement"] = "ecos", getattr(res, "placement", {})
        if res.realtime is not None:
            meta["realtime"] = realtime_record(res.realtime)
        if res.links:
            meta["links"] = res.links     # what each link with an effect did (cosim/links.py)
        out.write("indices.json", lambda p: p.write_text(json.dumps(meta, indent=2)))
        if "mat" in formats:
            out.write("results.mat", lambda p: write_mat(res, p, mat_extra(sig, indices, sc)))
        if "html" in formats:
            out.write("results.html", lambda p: write_html({sc.name: res}, p, f"{sc.name} ({exp.algorithm.value})"))
        lay = layout_of(sc.mission)
        if plots and len(res.time) > 1 and all(n in sig for n in lay.index_signals + ("x", "y")):
            plot = plot_mission6 if lay.dof == 6 else plot_mission
            try:
                plot(sig, sc.mission.waypoints, out.staging_folder(), f"{sc.name} ({exp.algorithm.value})")
            except OSError as exc:
                raise OutputError(f"could not write the plots into {str(out.path)!r}: {exc.strerror or exc}; "
                                  "the folder's previous results are unchanged") from None
        files = out.commit()
    return RunOutput(res, indices, files)
