"""Turn the .fmu that pythonfmu 0.7.0 (pythonfmu3) writes into a valid, reproducible FMI 2.0 (3.0) co-simulation FMU.

What pythonfmu 0.7.0 gets wrong, and what this module writes instead (from the :class:`Var` declarations):

* ``ModelStructure``: 0.7.0 lists ``<Outputs>`` without ``dependencies`` and no ``<InitialUnknowns>``.
  Written here: every output with ``dependencies`` = the inputs it depends on within a step
  (``Var.depends_on``; None = all inputs); ``<InitialUnknowns>`` = outputs with initial approx/calculated
  and calculated parameters, depending on their declared inputs plus every parameter and every local
  with initial exact/approx (conservative: an initial output may be computed from any of them).
* Integer/Boolean variables get variability ``continuous`` from 0.7.0 (illegal); the declared one is used.
* ``UnitDefinitions`` for every unit used, ``unit=`` on every Real that has one, ``min``/``max`` where
  declared, ``start`` exactly where FMI 2.0 requires it.
* ``DefaultExperiment`` startTime 0, stepSize 0.5 (the project's 2 Hz) unless configured otherwise.
* GUID: 0.7.0 uses uuid1() (time + MAC); here it is a uuid5 of the FMU's source hash. 0.7.0's
  ``fmi2Instantiate`` does not compare the GUID it is given, so nothing in the binary must match it;
  the build record ``resources/auvcosim_build.json`` carries the same GUID.
* ``generationDateAndTime`` is fixed (:data:`GENERATION_DATE`), so it says nothing about when.
* ``canGetAndSetFMUstate`` / ``canSerializeFMUstate``: 0.7.0 implements both (the state is a dict of all
  registered variables, serialised as JSON), so both are true for an :class:`InterfaceSlave`, whose whole
  state is declared. ``needsExecutionTool`` stays true: the FMU needs a Python with numpy.
* The zip: entries sorted, fixed timestamps (1980-01-01), fixed permissions, one compression level, so
  two builds of the same sources are byte-identical files.

FMI 3.0 (:func:`normalize_fmu3`): pythonfmu3 0.3.4 gets the same things wrong or leaves them out -- no
independent variable (fmpy then rejects the model description: "Exactly one independent variable must
be defined"), ``<Output>``/``<InitialUnknown>`` without ``dependencies``, ``instantiationToken`` from
uuid1 and ``generationDateAndTime`` = now, ``canGetAndSetFMUState``/``canSerializeFMUState`` false,
``canHandleVariableCommunicationStepSize`` copied from the last common option -- and the model description
is written here from the declarations and the FMI 3 layout of the adapter (``fmi3.fmi3_layout``): the
independent ``time`` at value reference 0, Float64/Int32/Boolean with units, ranges and start values,
uniform local vectors as array variables with ``<Dimension>``, ModelStructure with dependencies by
value reference (the same rules as above), the zip as above.
"""
from __future__ import annotations

import io
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence
from xml.etree import ElementTree as ET

from .core import (Causality, Initial, Var, VarType, check_interface, default_initial, has_start,
                   output_dependencies)
from .fmi3 import TIME, TIME_VR, TYPE_NAMES, fmi3_layout

__all__ = ["Experiment", "NormalizeError", "GENERATION_DATE", "ZIP_DATE", "normalize_model_description",
           "normalize_model_description_fmi3", "write_reproducible_zip", "normalize_fmu", "normalize_fmu3"]

GENERATION_DATE = "1980-01-01T00:00:00Z"
ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_FILE_MODE = 0o100644  # regular file rw-r--r--

# BaseUnit exponents (and factor) of the units this project uses; other units get a bare <Unit>.
_BASE_UNITS: dict[str, dict[str, str]] = {
    "m": {"m": "1"}, "s": {"s": "1"}, "kg": {"kg": "1"}, "rad": {"rad": "1"},
    "N": {"kg": "1", "m": "1", "s": "-2"}, "N.m": {"kg": "1", "m": "2", "s": "-2"},
    "m/s": {"m": "1", "s": "-1"}, "m/s2": {"m": "1", "s": "-2"}, "m.s": {"m": "1", "s": "1"},
    "rad/s": {"rad": "1", "s": "-1"}, "rad/s2": {"rad": "1", "s": "-2"}, "1/s": {"s": "-1"},
    "kg.m2": {"kg": "1", "m": "2"}, "deg": {"rad": "1", "factor": repr(math.pi / 180.0)},
}


class NormalizeError(ValueError):
    """The pythonfmu output does not match the declarations; ``problems`` lists every mismatch."""

    def __init__(self, problems: Sequence[str]):
        self.problems = list(problems)
        super().__init__("cannot normalise FMU:\n" + "\n".join(f"  - {p}" for p in self.problems))


@dataclass(frozen=True)
class Experiment:
    """DefaultExperiment of the model description [s]."""

    start_time: float = 0.0
    step_size: float = 0.5
    stop_time: float | None = None

    def __post_init__(self):
        problems = []
        for name in ("start_time", "step_size", "stop_time"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
                problems.append(f"{name} = {v!r} is not a finite number")
        if not problems and self.step_size <= 0:
            problems.append(f"step_size = {self.step_size!r} s is outside the allowed range (0, inf) s")
        if not problems and self.stop_time is not None and self.stop_time <= self.start_time:
            problems.append(f"stop_time = {self.stop_time!r} s must be > start_time = {self.start_time!r} s")
        if problems:
            raise ValueError("invalid Experiment: " + "; ".join(problems))


def _num(var: Var, value) -> str:
    if var.type == VarType.Real:
        return repr(float(value))
    return str(int(value))


def _value(var: Var, value) -> str:
    if var.type == VarType.Boolean:
        return "true" if value else "false"
    if var.type == VarType.String:
        return str(value)
    return _num(var, value)


def _check_raw(raw: ET.Element, variables: Sequence[Var]) -> list[str]:
    problems = []
    raw_vars = raw.findall("./ModelVariables/ScalarVariable")
    got = [(sv.get("name"), sv.get("valueReference")) for sv in raw_vars]
    want = [(v.name, str(vr)) for vr, v in enumerate(variables)]
    if got != want:
        problems.append(f"pythonfmu registered (name, valueReference) {got}, the declaration says {want}: "
                        "register exactly the INTERFACE tuple, in order, and nothing else")
    for sv, v in zip(raw_vars, variables):
        child = list(sv)
        if child and child[0].tag != v.type.value:
            problems.append(f"{v.name}: registered as {child[0].tag}, declared {v.type.value}")
    if raw.find("CoSimulation") is None:
        problems.append("no <CoSimulation> element in pythonfmu's modelDescription.xml")
    return problems


# -- the skeleton both standards share ---------------------------------------------------------------

def _root(raw: ET.Element, head: Mapping[str, str], tail: Mapping[str, str], generation_tool: str) -> ET.Element:
    """<fmiModelDescription>: ``head`` (version, name, token), pythonfmu's description .. license, the
    generation tool and date, ``tail``."""
    attrib = dict(head)
    for key in ("description", "author", "version", "copyright", "license"):
        if raw.get(key):
            attrib[key] = raw.get(key)
    attrib.update(generationTool=generation_tool, generationDateAndTime=GENERATION_DATE,
                  variableNamingConvention="structured", **tail)
    return ET.Element("fmiModelDescription", attrib)


def _common_sections(root: ET.Element, raw: ET.Element, units, experiment: Experiment) -> None:
    """<UnitDefinitions> (when there are units), pythonfmu's <LogCategories>, <DefaultExperiment>."""
    if units:
        unit_defs = ET.SubElement(root, "UnitDefinitions")
        for u in sorted(units):
            unit = ET.SubElement(unit_defs, "Unit", {"name": u})
            if u in _BASE_UNITS:
                ET.SubElement(unit, "BaseUnit", _BASE_UNITS[u])

    categories = raw.find("LogCategories")
    if categories is not None and len(categories):
        cats = ET.SubElement(root, "LogCategories")
        for c in categories:
            ET.SubElement(cats, "Category", {k: c.get(k) for k in ("name", "description") if c.get(k)})

    exp = {"startTime": repr(float(experiment.start_time))}
    if experiment.stop_time is not None:
        exp["stopTime"] = repr(float(experiment.stop_time))
    exp["stepSize"] = repr(float(experiment.step_size))
    ET.SubElement(root, "DefaultExperiment", exp)


def _is_init_known(v: Var) -> bool:
    """Known during initialization besides the inputs: parameters and locals the host may set (exact/approx)."""
    return (v.causality == Causality.parameter
            or (v.causality == Causality.local
                and (v.initial or default_initial(v.causality, v.variability)) in (Initial.exact, Initial.approx)))


def _is_initial_unknown(v: Var) -> bool:
    return (v.causality == Causality.calculatedParameter
            or (v.causality == Causality.output
                and (v.initial or default_initial(v.causality, v.variability)) in (Initial.approx, Initial.calculated)))


def _typed_attributes(v: Var) -> dict:
    """unit, min, max of a variable (both standards write them alike; FMI 2 on the type element)."""
    typed = {}
    if v.type == VarType.Real and v.unit:
        typed["unit"] = v.unit
    if v.min is not None:
        typed["min"] = _num(v, v.min)
    if v.max is not None:
        typed["max"] = _num(v, v.max)
    return typed


def _serialised(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8",
                                                                     xml_declaration=False) + b"\n"


# -- FMI 2.0 ------------------------------------------------------------------------------------------

def normalize_model_description(raw_xml: bytes, variables: tuple[Var, ...], *, guid: str,
                                experiment: Experiment = Experiment(), generation_tool: str,
                                can_handle_state: bool = True) -> bytes:
    """Return the normalised modelDescription.xml for pythonfmu's ``raw_xml`` and the declarations."""
    check_interface(variables)
    raw = ET.fromstring(raw_xml)
    problems = _check_raw(raw, variables)
    if problems:
        raise NormalizeError(problems)
    cs_raw = raw.find("CoSimulation")
    root = _root(raw, {"fmiVersion": "2.0", "modelName": raw.get("modelName"), "guid": guid},
                 {"numberOfEventIndicators": "0"}, generation_tool)

    flag = "true" if can_handle_state else "false"
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": cs_raw.get("modelIdentifier"),
        "needsExecutionTool": "true",
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": flag,
        "canSerializeFMUstate": flag,
        "providesDirectionalDerivative": "false",
    })
    _common_sections(root, raw, {v.unit for v in variables if v.unit}, experiment)

    model_vars = ET.SubElement(root, "ModelVariables")
    for vr, v in enumerate(variables):
        sv = {"name": v.name, "valueReference": str(vr)}
        if v.description:
            sv["description"] = v.description
        sv.update(causality=v.causality.name, variability=v.variability.name)
        if v.initial is not None:
            sv["initial"] = v.initial.name
        node = ET.SubElement(model_vars, "ScalarVariable", sv)
        typed = _typed_attributes(v)
        if has_start(v):
            typed["start"] = _value(v, v.start)
        ET.SubElement(node, v.type.value, typed)

    index = {v.name: i + 1 for i, v in enumerate(variables)}  # ModelStructure indices are 1-based
    deps = output_dependencies(variables)
    init_knowns = [index[v.name] for v in variables if _is_init_known(v)]
    structure = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in variables if v.causality == Causality.output]
    if outputs:
        out_node = ET.SubElement(structure, "Outputs")
        for v in outputs:
            ET.SubElement(out_node, "Unknown", {"index": str(index[v.name]),
                                                "dependencies": " ".join(str(index[d]) for d in deps[v.name])})
    initial_unknowns = [v for v in variables if _is_initial_unknown(v)]
    if initial_unknowns:
        init_node = ET.SubElement(structure, "InitialUnknowns")
        for v in initial_unknowns:
            known = sorted(set(init_knowns) | {index[d] for d in deps.get(v.name, ())})
            ET.SubElement(init_node, "Unknown", {"index": str(index[v.name]),
                                                 "dependencies": " ".join(map(str, known))})
    return _serialised(root)


# -- FMI 3.0 ------------------------------------------------------------------------------------------

def _check_raw_fmi3(raw: ET.Element, expected: Sequence[tuple[str, str, str]]) -> list[str]:
    problems = []
    got = [(e.tag, e.get("name"), e.get("valueReference")) for e in raw.find("ModelVariables") or ()]
    if got != list(expected):
        problems.append(f"pythonfmu3 registered (type, name, valueReference) {got}, the FMI 3 layout of the "
                        f"declaration is {list(expected)}: register exactly the layout, in order")
    if raw.find("CoSimulation") is None:
        problems.append("no <CoSimulation> element in pythonfmu3's modelDescription.xml")
    return problems


def _starts(var: Var, values) -> str:
    return " ".join(_value(var, v) for v in values)


def normalize_model_description_fmi3(raw_xml: bytes, variables: tuple[Var, ...], *, guid: str,
                                     experiment: Experiment = Experiment(), generation_tool: str,
                                     can_handle_state: bool = True) -> bytes:
    """Return the FMI 3.0 modelDescription.xml for pythonfmu3's ``raw_xml`` and the declarations."""
    check_interface(variables)
    layout = fmi3_layout(variables)
    raw = ET.fromstring(raw_xml)
    expected = [("Float64", TIME, str(TIME_VR))] + [(TYPE_NAMES[fv.type], fv.name, str(fv.vr)) for fv in layout]
    problems = _check_raw_fmi3(raw, expected)
    if problems:
        raise NormalizeError(problems)
    cs_raw = raw.find("CoSimulation")
    root = _root(raw, {"fmiVersion": "3.0", "modelName": raw.get("modelName"), "instantiationToken": guid}, {},
                 generation_tool)

    flag = "true" if can_handle_state else "false"
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": cs_raw.get("modelIdentifier"),
        "needsExecutionTool": "true",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": flag,
        "canSerializeFMUState": flag,
        "providesDirectionalDerivative": "false",
        "providesAdjointDerivatives": "false",
        "providesPerElementDependencies": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false",
        "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false",
    })
    _common_sections(root, raw, {v.unit for v in variables if v.unit} | {"s"}, experiment)  # "s": time's unit

    model_vars = ET.SubElement(root, "ModelVariables")
    ET.SubElement(model_vars, "Float64", {"name": TIME, "valueReference": str(TIME_VR),
                                           "description": "simulation time", "causality": "independent",
                                           "variability": "continuous", "unit": "s"})
    for fv in layout:
        v = fv.members[0]
        attrs = {"name": fv.name, "valueReference": str(fv.vr)}
        description = raw.find(f"ModelVariables/*[@valueReference='{fv.vr}']").get("description")
        if description:
            attrs["description"] = description
        attrs.update(causality=v.causality.name, variability=v.variability.name)
        if v.initial is not None:
            attrs["initial"] = v.initial.name
        attrs.update(_typed_attributes(v))
        if has_start(v) and v.type != VarType.String:
            attrs["start"] = _starts(v, [m.start for m in fv.members])
        node = ET.SubElement(model_vars, TYPE_NAMES[v.type], attrs)
        if has_start(v) and v.type == VarType.String:
            ET.SubElement(node, "Start", {"value": str(v.start)})
        if fv.is_array:
            ET.SubElement(node, "Dimension", {"start": str(fv.size)})

    vr_of = {m.name: fv.vr for fv in layout for m in fv.members}
    deps = output_dependencies(variables)
    init_knowns = sorted({vr_of[v.name] for v in variables if _is_init_known(v)})
    structure = ET.SubElement(root, "ModelStructure")
    for v in variables:
        if v.causality == Causality.output:
            ET.SubElement(structure, "Output", {"valueReference": str(vr_of[v.name]),
                                                "dependencies": " ".join(str(vr_of[d]) for d in deps[v.name])})
    for v in variables:
        if _is_initial_unknown(v):
            known = sorted(set(init_knowns) | {vr_of[d] for d in deps.get(v.name, ())})
            ET.SubElement(structure, "InitialUnknown", {"valueReference": str(vr_of[v.name]),
                                                        "dependencies": " ".join(map(str, known))})
    return _serialised(root)


def write_reproducible_zip(entries: Mapping[str, bytes], out_path: Path) -> Path:
    """Write ``entries`` (arcname -> bytes) sorted, with fixed dates/permissions/compression, atomically."""
    out_path = Path(out_path)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # unix, so external_attr means st_mode
            info.external_attr = _FILE_MODE << 16
            zf.writestr(info, entries[name], compress_type=zipfile.ZIP_DEFLATED, compresslevel=9)
    tmp = out_path.with_name(out_path.name + ".tmp")
    tmp.write_bytes(buf.getvalue())
    tmp.replace(out_path)
    return out_path


def _read_raw(raw_fmu: Path, drop_prefixes: Sequence[str]) -> dict[str, bytes]:
    entries: dict[str, bytes] = {}
    with zipfile.ZipFile(raw_fmu) as zf:
        for info in zf.infolist():
            name = info.filename
            if info.is_dir() or "__pycache__/" in name or name.endswith(".pyc"):
                continue
            if any(name.startswith(p) for p in drop_prefixes):
                continue
            entries[name] = zf.read(name)
    if "modelDescription.xml" not in entries:
        raise NormalizeError([f"{raw_fmu} has no modelDescription.xml"])
    return entries


def _normalize(describe, raw_fmu: Path, out_fmu: Path, variables: tuple[Var, ...], *, guid: str,
               generation_tool: str, experiment: Experiment, extra_entries: Mapping[str, bytes] | None,
               drop_prefixes: Sequence[str], can_handle_state: bool) -> Path:
    entries = _read_raw(raw_fmu, drop_prefixes)
    entries["modelDescription.xml"] = describe(
        entries["modelDescription.xml"], variables, guid=guid, experiment=experiment,
        generation_tool=generation_tool, can_handle_state=can_handle_state)
    for name, data in (extra_entries or {}).items():
        entries[name] = data
    return write_reproducible_zip(entries, out_fmu)


def normalize_fmu(raw_fmu: Path, out_fmu: Path, variables: tuple[Var, ...], *, guid: str,
                  generation_tool: str, experiment: Experiment = Experiment(),
                  extra_entries: Mapping[str, bytes] | None = None,
                  drop_prefixes: Sequence[str] = (), can_handle_state: bool = True) -> Path:
    """Rewrite pythonfmu's ``raw_fmu`` into ``out_fmu``: normalised XML, ``extra_entries`` added, entries
    under ``drop_prefixes`` and byte-code caches removed, reproducible zip."""
    return _normalize(normalize_model_description, raw_fmu, out_fmu, variables, guid=guid,
                      generation_tool=generation_tool, experiment=experiment, extra_entries=extra_entries,
                      drop_prefixes=drop_prefixes, can_handle_state=can_handle_state)


def normalize_fmu3(raw_fmu: Path, out_fmu: Path, variables: tuple[Var, ...], *, guid: str,
                   generation_tool: str, experiment: Experiment = Experiment(),
                   extra_entries: Mapping[str, bytes] | None = None,
                   drop_prefixes: Sequence[str] = (), can_handle_state: bool = True) -> Path:
    """:func:`normalize_fmu` for pythonfmu3's FMI 3.0 output."""
    return _normalize(normalize_model_description_fmi3, raw_fmu, out_fmu, variables, guid=guid,
                      generation_tool=generation_tool, experiment=experiment, extra_entries=extra_entries,
                      drop_prefixes=drop_prefixes, can_handle_state=can_handle_state)
