"""The AUV system in other tools: the closed loop as one FMU, and one scenario in every importer.

* :func:`export_fmu` -- ``auv-cosim export-fmu``: the scenario's system, exported as an SSP archive,
  read back and built into one FMU Container (:mod:`.container`) exposing the recorded signals
  (:data:`CONTAINER_OUTPUTS`: true state, measurements, desired states, tau, theta^, observer
  estimates, way-point index) and the parameters worth tuning (:data:`TUNABLE`), with the
  scenario's values as start values.
* :func:`interop` -- ``auv-cosim interop``: one scenario in our Gauss-Seidel and Jacobi masters,
  libcosim, ecos and fmpy.ssp on the exported SSP, and the one-FMU form in fmpy, libcosim, ecos and
  the plain C host; each compared with the reference run of matching semantics (one row each of
  ``interop.csv``).
"""
from __future__ import annotations

import csv
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from auvcosim.fmus.build import FMUS_ROOT, build_fmu, is_stale
from auvcosim.orchestrator.cosim.container import ContainerBuild, ContainerSpec, build_container
from auvcosim.orchestrator.cosim.master import Algorithm, read_interface
from auvcosim.orchestrator.cosim.ssp import export_ssp, load_ssp

from .auv_system import FMU_NAMES, SIGNAL_MAP, component_parameters, ensure_fmus
from .closed_loop import SIGNALS
from .runner import scenario_experiment, scenario_system
from .scenario import Scenario

#: container output name (the FMU variable's own name) -> (instance, variable): the mission signals
CONTAINER_OUTPUTS = {SIGNAL_MAP[n][1]: SIGNAL_MAP[n] for n in SIGNALS[1:]}


def _vec(name: str, n: int) -> tuple[str, ...]:
    return tuple(f"{name}[{i}]" for i in range(1, n + 1))


#: instance -> parameters exposed by the one-FMU form (name there: "instance.parameter")
TUNABLE = {
    "plant": ("parameter_set",),
    "sensors": ("noise_enabled", "seed"),
    "guidance": ("u_c", "rho0"),
    "controller": ("law", "adaptive", *_vec("Lambda", 3), *_vec("K_D", 3), *_vec("Gamma", 8), "modification",
                   "mod_gain"),
}


def container_spec(sc: Scenario, fmi_version: int = 2, algorithm: Algorithm | None = None,
                   components=None) -> ContainerSpec:
    """The :class:`ContainerSpec` of the one-FMU form of ``sc``. A swapped component (``components``:
    names present in the system) exposes only the outputs and parameters its FMU has."""
    alg = Algorithm.parse(algorithm) if algorithm is not None else sc.algorithm
    outputs = dict(CONTAINER_OUTPUTS)
    params = {f"{inst}.{p}": (inst, p) for inst, names in TUNABLE.items() for p in names}
    if components is not None:
        outputs = {k: v for k, v in outputs.items() if v[1] in components.get(v[0], ())}
        params = {k: v for k, v in params.items() if v[1] in components.get(v[0], ())}
    return ContainerSpec(outputs=outputs, parameters=params, step_size=sc.mission.step, algorithm=alg,
                         fmi_version=fmi_version, stop_time=sc.mission.duration)


def export_fmu(sc: Scenario, out, fmi_version: int = 2, algorithm: Algorithm | None = None,
               fmu_dir=None) -> ContainerBuild:
    """Build the closed loop of ``sc`` as one FMU at ``out``: exported as an SSP, read back, packed by
    the FMU Container (see the module docstring)."""
    fmus = ensure_fmus(fmu_dir)
    with tempfile.TemporaryDirectory(prefix="auvcosim_export_fmu_") as tmp:
        ssp = export_ssp(scenario_system(sc, fmus), scenario_experiment(sc), Path(tmp) / "system.ssp", name=sc.name)
        system, _ = load_ssp(ssp, Path(tmp) / "ssp")
        have = {c.name: set(read_interface(c.fmu)[1]) for c in system.components}
        return build_container(system, container_spec(sc, fmi_version, algorithm, have), out)


def build_scenario_fmus(sc: Scenario, out_dir, force: bool = False) -> dict:
    """Build the FMUs of ``sc`` with the scenario's parameters as their start values (in
    modelDescription.xml and in the slaves' own defaults) into ``out_dir``, missing or stale ones
    only; returns {name: path}. A component the scenario swaps for its own FMU is not built."""
    params = component_parameters(sc.mission)
    out_dir = Path(out_dir)
    paths = {}
    for name in FMU_NAMES:
        if name in sc.components:
            continue
        folder, target = FMUS_ROOT / name, out_dir / f"{name}.fmu"
        if force or is_stale(folder, target, starts=params[name]):
            build_fmu(folder, out_dir, starts=params[name], scenario=sc.name)
        paths[name] = target
    return paths
