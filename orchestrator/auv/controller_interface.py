"""The controller interface: what a controller FMU must offer to take the controller's place in the AUV system.

This is the contract documented in docs/controller-interface.md (names, causalities, units, timing); that
page is checked against :data:`CONTROLLER_PORTS` by the tests, and so is the project's own controller FMU.
Anything else an FMU declares (parameters, extra outputs, locals) is its own business: the system sets no
parameter of a foreign controller and connects only these ports.

:func:`controller_problems` lists every way an FMU misses the contract, before anything runs: the
connection checks are the master's own (:func:`auvcosim.orchestrator.cosim.master.check_system` on the AUV system with the
controller swapped: missing variable, wrong causality, wrong type), plus co-simulation support and units.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from auvcosim.orchestrator.cosim.master import check_system, read_interface

from .auv_system import auv_system
from .closed_loop import MissionConfig

#: Where the contract is written for people (relative to the repository root).
INTERFACE_DOC = "docs/controller-interface.md"


@dataclass(frozen=True)
class Port:
    """One variable of the contract: FMI name, causality, unit, what it is connected to, meaning."""

    name: str
    causality: str      # "input" | "output"
    unit: str
    peer: str           # the instance.variable at the other end: the producer of an input, the consumer of an output
    description: str


_DESIRED = (("psi_d", "rad", "desired heading ψ_d"), ("r_d", "rad/s", "desired yaw rate r_d"),
            ("rdot_d", "rad/s2", "desired yaw acceleration ṙ_d"), ("u_d", "m/s", "desired surge speed u_d"),
            ("udot_d", "m/s2", "desired surge acceleration u̇_d"), ("v_d", "m/s", "desired sway speed v_d"),
            ("vdot_d", "m/s2", "desired sway acceleration v̇_d"))

#: The contract, inputs first (in the order the AUV system connects them), then the outputs.
CONTROLLER_PORTS = (
    *(Port(n, "input", u, f"guidance.{n}", d) for n, u, d in _DESIRED),
    Port("psi_m", "input", "rad", "sensors.psi_m", "measured heading ψ (noisy when noise is on)"),
    Port("u_m", "input", "m/s", "sensors.u_m or observer.u_hat", "measured (or observed) surge speed u"),
    Port("v_m", "input", "m/s", "sensors.v_m or observer.v_hat", "measured (or observed) sway speed v"),
    Port("r_m", "input", "rad/s", "sensors.r_m", "measured yaw rate r"),
    Port("tau_X", "output", "N", "plant.tau_X", "surge force, held by the plant until the next communication point"),
    Port("tau_Y", "output", "N", "plant.tau_Y", "sway force, held likewise"),
    Port("tau_N", "output", "N.m", "plant.tau_N", "yaw moment, held likewise"),
)
INPUT_NAMES = tuple(p.name for p in CONTROLLER_PORTS if p.causality == "input")
OUTPUT_NAMES = tuple(p.name for p in CONTROLLER_PORTS if p.causality == "output")


def _unit(var) -> str | None:
    """The unit an fmpy ScalarVariable declares (its own, else its declared type's), or None."""
    unit = getattr(var, "unit", None)
    if unit is None and getattr(var, "declaredType", None) is not None:
        unit = getattr(var.declaredType, "unit", None)
    return unit or None


def controller_problems(fmu, fmus: dict, label: str | None = None) -> list[str]:
    """Every way the FMU file ``fmu`` misses the controller contract ([] if it fits).

    fmus  : {name: path} of the AUV system's five FMUs (the other ends of the connections)
    label : how the messages name the controller (default: the file name)
    """
    who = label or Path(fmu).name
    if not Path(fmu).is_file():
        return [f"{who}: FMU file {str(fmu)!r} does not exist"]
    try:
        md, variables = read_interface(fmu)
    except Exception as exc:  # noqa: BLE001 -- not an FMU, a broken archive or description: one problem
        return [f"{who}: cannot read {str(fmu)!r} as an FMU: {type(exc).__name__}: {exc}"]
    problems = []
    if md.coSimulation is None:
        problems.append(f"{who}: {str(fmu)!r} does not support co-simulation")
    system = auv_system(MissionConfig(), fmus).replace_component("controller", str(fmu), {})
    interfaces = {c.name: read_interface(c.fmu)[1] for c in system.components if c.name != "controller"}
    interfaces["controller"] = variables
    for p in check_system(system, interfaces):
        if "controller" in p:
            problems.append(f"{who}: {p}")
    for port in CONTROLLER_PORTS:
        var = variables.get(port.name)
        if var is None:
            continue   # reported by check_system
        unit = _unit(var)
        if unit is not None and unit != port.unit:
            problems.append(f"{who}: {port.name} has unit {unit!r}, the interface needs {port.unit!r}")
    return list(dict.fromkeys(problems))
