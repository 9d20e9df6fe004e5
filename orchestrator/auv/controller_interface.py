"""The controller interface: what a controller FMU must offer to take the controller's place in the AUV system,
for each DOF set (:data:`PORTS`: the 3-DOF :data:`CONTROLLER_PORTS`, the 6-DOF :data:`CONTROLLER6_PORTS`).

This is the contract documented in docs/controller-interface.md (names, causalities, units, timing); that
page is checked against the ports by the tests, and so are the project's own controller FMUs.
Anything else an FMU declares (parameters, extra outputs, locals) is its own business: the system sets no
parameter of a foreign controller and connects only these ports.

:func:`controller_problems` lists every way an FMU misses the contract, before anything runs: the
connection checks are the master's own (:func:`auvcosim.orchestrator.cosim.master.check_system` on the AUV system with the
controller swapped: missing variable, wrong causality, wrong type), plus co-simulation support and units.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from auvcosim.models import control6 as c6
from auvcosim.orchestrator.cosim.master import check_system, read_interface

from .auv_system import auv_system, dof_problems
from .layout import DOF_NAMES, PLANAR, SPATIAL, Layout
from .mission import MISSION_CLASSES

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

_COORD = ("x", "y", "z", "φ", "θ", "ψ")
_FORCE_UNITS = ("N", "N", "N", "N.m", "N.m", "N.m")
_G, _S, _O = (SPATIAL.instance(r) for r in ("guidance", "sensors", "observer"))
_VELOCITY = dict(SPATIAL.velocities)
_MEASURED6 = SPATIAL.controller_measured[:6] + tuple(_VELOCITY) + SPATIAL.controller_measured[6:]

#: The 6-DOF contract: the 18 desired values (pose, its rate -- for a velocity-controlled DOF the body
#: velocity -- and acceleration of each DOF's controlled coordinate), the measured pose and velocities,
#: the six generalised forces.
CONTROLLER6_PORTS = (
    *(Port(v, "input", u, f"{_G}.{v}", f"desired {what} of the {dof} coordinate")
      for k, what in enumerate(("pose", "rate", "acceleration"))
      for (_, v), dof, u in zip(SPATIAL.desired[6 * k:6 * k + 6], DOF_NAMES, c6.DESIRED6_UNITS[6 * k:6 * k + 6])),
    *(Port(n, "input", u, f"{_S}.{n}" + (f" or {_O}.{_VELOCITY[n]}" if n in _VELOCITY else ""),
           f"measured {'(or observed) ' if n in _VELOCITY else ''}{n[:-2]}")
      for n, u in zip(_MEASURED6, c6.DESIRED6_UNITS[:12])),
    *(Port(n, "output", u, f"{SPATIAL.instance('plant')}.{n}",
           f"generalised force {n[4:]}, held by the plant until the next communication point")
      for n, u in zip(SPATIAL.tau, _FORCE_UNITS)),
)
#: The contract of each DOF set.
PORTS = {PLANAR.dof: CONTROLLER_PORTS, SPATIAL.dof: CONTROLLER6_PORTS}


def _unit(var) -> str | None:
    """The unit an fmpy ScalarVariable declares (its own, else its declared type's), or None."""
    unit = getattr(var, "unit", None)
    if unit is None and getattr(var, "declaredType", None) is not None:
        unit = getattr(var.declaredType, "unit", None)
    return unit or None


def controller_problems(fmu, fmus: dict, label: str | None = None, layout: Layout = PLANAR) -> list[str]:
    """Every way the FMU file ``fmu`` misses the controller contract of ``layout``'s DOF set ([] if it fits).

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
    name = layout.instance("controller")
    system = auv_system(MISSION_CLASSES[layout.dof](), fmus).replace_component(name, str(fmu), {})
    problems += [f"{who}: {p}" for p in dof_problems(system, layout)]     # the other DOF set's controller
    interfaces = {c.name: read_interface(c.fmu)[1] for c in system.components if c.name != name}
    interfaces[name] = variables
    for p in check_system(system, interfaces):
        if name in p:
            problems.append(f"{who}: {p}")
    for port in PORTS[layout.dof]:
        var = variables.get(port.name)
        if var is None:
            continue   # reported by check_system
        unit = _unit(var)
        if unit is not None and unit != port.unit:
            problems.append(f"{who}: {port.name} has unit {unit!r}, the interface needs {port.unit!r}")
    return list(dict.fromkeys(problems))
