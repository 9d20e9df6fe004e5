"""A whole system as one FMU: an FMU Container (fmu-manipulation-toolbox) built from a :class:`System`.

Renault's ``fmu-manipulation-toolbox`` (PyPI, ``fmucontainer``) packs FMUs and their links into one
co-simulation FMU whose own binary steps the embedded FMUs at a fixed internal step -- for tools
that take one FMU (Simulink, Dymola, a test bench, ``fmpy.simulate_fmu``). :func:`build_container`
drives its Python API from a :class:`System` (for instance one read back from an exported SSP):

* every component becomes an embedded FMU named after its instance, every connection a link;
* every component parameter becomes a *start value* of the container (the toolbox's SSP reader
  ignores ``.ssv`` files, so an SSP read by ``fmucontainer`` directly runs the FMUs' defaults);
* ``ContainerSpec.outputs`` are exposed as container outputs (a linked output stays linked and is
  exposed as well), ``ContainerSpec.parameters`` as container parameters (start = the component's
  value, else the FMU's);
* ``Algorithm.GAUSS_SEIDEL`` builds the toolbox's *sequential* mode, stepping the FMUs in
  ``System.order``; ``Algorithm.JACOBI`` its default *parallel* mode (every FMU on the values of the
  previous communication point).

Semantics (read in the toolbox's builder and measured, see docs/interop.md, "Using the FMUs in another tool"):
the container initialises the embedded FMUs in the topological order of the links, cutting a loop
before its first FMU in the configuration, which is initialised "without the values its inputs get
from the loop" (the toolbox warns). That is what our master does too (causal order, then one final
propagation before the first step), so for a loop cut at an FMU without direct feedthrough -- the
plant -- both give the same values at every step.

The toolbox writes a random GUID and the build time into the container's modelDescription, so two
builds are not byte-identical; the container's DefaultExperiment is set to the system's here.
"""
from __future__ import annotations

import io
import logging
import re
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping
from xml.etree import ElementTree as ET

from .errors import ConfigurationError
from .limits import FMI_VERSIONS
from .master import Algorithm, System, read_interface

INSTALL_HINT = "pip install fmu-manipulation-toolbox"


@dataclass(frozen=True)
class ContainerSpec:
    """What the container exposes and how it steps.

    outputs    : container output name -> (instance, variable) of an output of a component
    parameters : container parameter name -> (instance, variable) of a parameter of a component
    step_size  : internal (and communication) step [s]
    algorithm  : Gauss-Seidel (the toolbox's sequential mode, in ``System.order``) or Jacobi (parallel)
    fmi_version: 2 or 3 -- the container's own interface; the embedded FMUs keep theirs
    start_time, stop_time : the container's DefaultExperiment [s]
    """

    outputs: Mapping[str, tuple[str, str]]
    parameters: Mapping[str, tuple[str, str]] = field(default_factory=dict)
    step_size: float = 0.5
    algorithm: Algorithm = Algorithm.GAUSS_SEIDEL
    fmi_version: int = 2
    start_time: float = 0.0
    stop_time: float | None = None


@dataclass(frozen=True)
class ContainerBuild:
    """The built container and what the toolbox warned about while building it."""

    path: Path
    warnings: tuple[str, ...]
    toolbox_version: str


def toolbox_version() -> str | None:
    """Version of the installed fmu-manipulation-toolbox, or None when it is not installed."""
    try:
        from fmu_manipulation_toolbox.version import __version__
    except ImportError:
        return None
    return str(__version__)


def _start_text(value) -> str | bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _check(system: System, spec: ContainerSpec) -> list[str]:
    problems = [f"connection {c}: the FMU Container has no link effects (delay, jitter, drops); only this "
                "project's master runs them" for c in system.connections if c.has_link_effect]
    if spec.fmi_version not in FMI_VERSIONS:
        problems.append(f"fmi_version = {spec.fmi_version!r} is not one of {list(FMI_VERSIONS)}")
    names = {c.name for c in system.components}
    interfaces = {c.name: read_interface(c.fmu)[1] for c in system.components}
    linked = {f"{c.start[0]}.{c.start[1]}" for c in system.connections}
    for what, table, causalities in (("output", spec.outputs, ("output",)),
                                     ("parameter", spec.parameters, ("parameter",))):
        for exposed, (inst, var) in table.items():
            if not re.fullmatch(r"[A-Za-z_][\w.]*(\[\d+\])?", exposed, re.ASCII):
                problems.append(f"container {what} name {exposed!r} is not an FMI structured name")
            if exposed in linked:
                problems.append(f"container {what} name {exposed!r} is the name the container gives the link "
                                f"from {exposed}: choose another")
            if inst not in names:
                problems.append(f"container {what} {exposed!r}: no component {inst!r} (have {sorted(names)})")
                continue
            v = interfaces[inst].get(var)
            if v is None:
                problems.append(f"container {what} {exposed!r}: {inst} has no variable {var!r}")
            elif v.causality not in causalities:
                problems.append(f"container {what} {exposed!r}: {inst}.{var} is a {v.causality}, not a {what}")
    clash = set(spec.outputs) & set(spec.parameters)
    if clash:
        problems.append(f"names used for both an output and a parameter: {sorted(clash)}")
    return problems


class _Collect(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


def _set_default_experiment(fmu: Path, spec: ContainerSpec) -> None:
    """Rewrite the container's DefaultExperiment (the toolbox takes stopTime from an embedded FMU)."""
    with zipfile.ZipFile(fmu) as zf:
        entries = [(info, zf.read(info.filename)) for info in zf.infolist()]
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for info, data in entries:
            if info.filename == "modelDescription.xml":
                root = ET.fromstring(data)
                de = root.find("DefaultExperiment")
                if de is None:
                    de = ET.SubElement(root, "DefaultExperiment")
                de.set("startTime", repr(float(spec.start_time)))
                de.set("stepSize", repr(float(spec.step_size)))
                if spec.stop_time is not None:
                    de.set("stopTime", repr(float(spec.stop_time)))
                elif "stopTime" in de.attrib:
                    del de.attrib["stopTime"]
                data = b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")
            zf.writestr(info, data)
    fmu.write_bytes(out.getvalue())


def build_container(system: System, spec: ContainerSpec, out) -> ContainerBuild:
    """Build ``system`` as one FMU at ``out`` (see the module docstring); raises ConfigurationError
    listing every problem of ``spec``, or naming the toolbox's complaint."""
    version = toolbox_version()
    if version is None:
        raise ConfigurationError(f"the FMU Container needs fmu-manipulation-toolbox ({INSTALL_HINT})", "container")
    from fmu_manipulation_toolbox.assembly import AssemblyError, AssemblyNode
    from fmu_manipulation_toolbox.container import FMUContainerError

    problems = _check(system, spec)
    if problems:
        raise ConfigurationError(problems, "container")
    out = Path(out)
    order = system.order or tuple(c.name for c in system.components)
    sequential = Algorithm.parse(spec.algorithm) is Algorithm.GAUSS_SEIDEL
    collect = _Collect()
    logger = logging.getLogger("fmu_manipulation_toolbox")
    old_level, old_propagate = logger.level, logger.propagate
    logger.addHandler(collect)
    logger.setLevel(logging.WARNING)
    logger.propagate = False
    try:
        with tempfile.TemporaryDirectory(prefix="auvcosim_container_") as tmp:
            work = Path(tmp)
            node = AssemblyNode(out.name if out.suffix == ".fmu" else out.name + ".fmu", step_size=spec.step_size,
                                sequential=sequential, auto_link=False, auto_input=False, auto_output=False,
                                auto_parameter=False)
            for name in order:
                comp = system.component(name)
                shutil.copyfile(comp.fmu, work / f"{name}.fmu")
                node.add_fmu(f"{name}.fmu")
            for conn in system.connections:
                node.add_link(f"{conn.start[0]}.fmu", conn.start[1], f"{conn.end[0]}.fmu", conn.end[1])
            for exposed, (inst, var) in spec.outputs.items():
                node.add_output(f"{inst}.fmu", var, exposed)
            for exposed, (inst, var) in spec.parameters.items():
                node.add_input(exposed, f"{inst}.fmu", var)
            for name in order:
                for pname, value in system.component(name).parameters.items():
                    node.add_start_value(f"{name}.fmu", pname, _start_text(value))
            try:
                node.make_fmu(work, fmi_version=spec.fmi_version)
            except (AssemblyError, FMUContainerError) as exc:
                raise ConfigurationError(f"fmu-manipulation-toolbox {version}: {getattr(exc, 'reason', exc)}",
                                         "container") from None
            built = work / node.name
            _set_default_experiment(built, spec)
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.move(str(built), out)
    finally:
        logger.removeHandler(collect)
        logger.setLevel(old_level)
        logger.propagate = old_propagate
    # unconnected outputs that are not exposed are expected; keep what says something about semantics
    warnings = tuple(m for m in collect.messages if "is not connected" not in m)
    return ContainerBuild(out, warnings, version)
