"""SSP 1.0 system descriptions: write and read ``.ssp`` archives for the generic master.

An archive holds ``SystemStructure.ssd`` (components, their connectors, connections, the
default experiment), the FMUs under ``resources/`` and one parameter-value file per component
(``resources/<component>.ssv``, bound with ``ssd:ParameterBinding source=...``). What SSP 1.0
cannot express natively -- the communication step, the co-simulation algorithm and the
Gauss-Seidel order -- is stored in an annotation of type ``org.auv-cosim.experiment`` on the
DefaultExperiment; other tools ignore it (libcosim takes the step from its own argument).
Written XML is validated against the SSP schema that ships with fmpy.
"""
from __future__ import annotations

import io
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from .archive import check_archive, safe_extract
from .errors import ConfigurationError
from .fmu_checks import checked_value, read_checked_interface
from .integrity import check_fmu_integrity
from .master import Algorithm, Component, Connection, Experiment, System, check_system, read_interface

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "auv": "https://auv-cosim.invalid/ssp-annotation/1",
}
ANNOTATION_TYPE = "org.auv-cosim.experiment"
for _p, _u in NS.items():
    ET.register_namespace(_p, _u)
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _fmt(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _type_tag(value, fmi_type: str | None = None) -> str:
    if fmi_type is not None:
        return fmi_type
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    if isinstance(value, str):
        return "String"
    return "Real"


def write_ssv(parameters: dict, name: str, types: dict | None = None) -> bytes:
    """An SSV parameter set ``name`` with one Parameter per item."""
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": name})
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    for pname, value in parameters.items():
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": pname})
        ET.SubElement(p, _q("ssv", _type_tag(value, (types or {}).get(pname))), {"value": _fmt(value)})
    return _xml_bytes(root)


def _xml_bytes(root) -> bytes:
    ET.indent(root)
    buf = io.BytesIO()
    ET.ElementTree(root).write(buf, encoding="UTF-8", xml_declaration=True)
    return buf.getvalue()


def write_ssd(system: System, exp: Experiment, interfaces: dict, name: str = "auv-cosim") -> bytes:
    """SystemStructure.ssd for ``system``; ``interfaces`` maps component -> {variable: ScalarVariable}."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": name})
    sysel = ET.SubElement(root, _q("ssd", "System"), {"name": name})
    elements = ET.SubElement(sysel, _q("ssd", "Elements"))
    for comp in system.components:
        c = ET.SubElement(elements, _q("ssd", "Component"), {
            "name": comp.name, "type": "application/x-fmu-sharedlibrary", "source": f"resources/{comp.name}.fmu"})
        conns = ET.SubElement(c, _q("ssd", "Connectors"))
        for v in interfaces[comp.name].values():
            if v.causality in ("input", "output") or (v.causality == "parameter" and v.name in comp.parameters):
                conn = ET.SubElement(conns, _q("ssd", "Connector"), {"name": v.name, "kind": v.causality})
                ET.SubElement(conn, _q("ssc", v.type))
        if comp.parameters:
            binds = ET.SubElement(c, _q("ssd", "ParameterBindings"))
            ET.SubElement(binds, _q("ssd", "ParameterBinding"), {"source": f"resources/{comp.name}.ssv"})
    connections = ET.SubElement(sysel, _q("ssd", "Connections"))
    for conn in system.connections:
        ET.SubElement(connections, _q("ssd", "Connection"), {
            "startElement": conn.start[0], "startConnector": conn.start[1],
            "endElement": conn.end[0], "endConnector": conn.end[1]})
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                       {"startTime": repr(float(exp.start_time)), "stopTime": repr(float(exp.stop_time))})
    anns = ET.SubElement(de, _q("ssd", "Annotations"))
    ann = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": ANNOTATION_TYPE})
    attrs = {"stepSize": repr(float(exp.step_size)), "algorithm": exp.algorithm.value}
    if system.order is not None:
        attrs["order"] = " ".join(system.order)
    ET.SubElement(ann, _q("auv", "Experiment"), attrs)
    return _xml_bytes(root)


def _validate_xml(data: bytes, schema: str, what: str) -> None:
    from fmpy.ssp.ssd import validate_tree
    from lxml import etree

    try:
        validate_tree(etree.fromstring(data), schema)
    except Exception as exc:  # fmpy raises a plain Exception listing the schema errors
        raise ConfigurationError(f"{what} does not validate against {schema}: {exc}", "SSP") from None


def export_ssp(system: System, exp: Experiment, path, name: str = "auv-cosim") -> Path:
    """Write ``system`` + ``exp`` as an SSP archive at ``path`` (reproducible: sorted, fixed dates).
    A connection with a link effect is refused (SSP cannot carry it; other importers would drop it).

    ``name`` names the system and every component's parameter set (``.ssv``): one name for the whole
    parameterisation, so a host that applies one named set (ecos: ``init(parameter_set=name)``) applies
    all of it, and libcosim and fmpy, which apply every bound set, are not affected."""
    interfaces = {}
    types = {}
    problems = [f"connection {c}: SSP 1.0 has no link effects (delay, jitter, drops); only this project's "
                "master runs them" for c in system.connections if c.has_link_effect]
    for comp in system.components:
        if not Path(comp.fmu).is_file():
            continue                      # check_system reports it
        interface, found = read_checked_interface(comp.name, comp.fmu)
        if interface is None:
            problems += found
            continue
        _, variables = interface
        interfaces[comp.name] = variables
        types[comp.name] = {p: variables[p].type for p in comp.parameters if p in variables}
        for pname, value in comp.parameters.items():
            if pname in variables:
                try:
                    checked_value(comp.name, variables[pname], value)
                except ConfigurationError as exc:
                    problems += exc.problems
    if problems:
        raise ConfigurationError(problems, "system")
    problems = check_system(system, interfaces)
    if problems:
        raise ConfigurationError(problems, "system")
    ssd = write_ssd(system, exp, interfaces, name)
    _validate_xml(ssd, "SystemStructureDescription.xsd", "SystemStructure.ssd")
    entries = {"SystemStructure.ssd": ssd}
    for comp in system.components:
        entries[f"resources/{comp.name}.fmu"] = Path(comp.fmu).read_bytes()
        if comp.parameters:
            ssv = write_ssv(comp.parameters, name, types[comp.name])
            _validate_xml(ssv, "SystemStructureParameterValues.xsd", f"resources/{comp.name}.ssv")
            entries[f"resources/{comp.name}.ssv"] = ssv
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for arcname in sorted(entries):
            info = zipfile.ZipInfo(arcname, date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            # an FMU is a zip of compressed members already: deflating it again saved 1.6 % of its size
            # and cost every reader (this master, libcosim, ecos) ~2 ms per FMU to inflate
            info.compress_type = zipfile.ZIP_STORED if arcname.endswith(".fmu") else zipfile.ZIP_DEFLATED
            zf.writestr(info, entries[arcname])
    return path


def _parse_value(el):
    tag = el.tag.split("}")[1]
    raw = el.get("value")
    if tag == "Real":
        return float(raw)
    if tag in ("Integer", "Enumeration"):
        return int(raw)
    if tag == "Boolean":
        if raw not in ("true", "false", "1", "0"):
            raise ConfigurationError(f"Boolean value {raw!r} is not true/false", "SSP")
        return raw in ("true", "1")
    return raw


def read_ssv(data: bytes) -> dict:
    root = ET.fromstring(data)
    out = {}
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        vals = list(p)
        if len(vals) != 1:
            raise ConfigurationError(f"parameter {p.get('name')!r} has {len(vals)} value elements", "SSP")
        out[p.get("name")] = _parse_value(vals[0])
    return out


def load_ssp(path, dest) -> tuple[System, Experiment]:
    """Read an SSP archive: extract it safely into ``dest`` and return (System, Experiment).

    Every problem of the description (unknown component, dangling connection, type or causality
    mismatch, an order that does not cover the components) is reported at once.
    """
    check_archive(path)
    dest = safe_extract(path, dest)
    ssd_path = dest / "SystemStructure.ssd"
    if not ssd_path.is_file():
        raise ConfigurationError(f"{str(path)!r} has no SystemStructure.ssd", "SSP")
    data = ssd_path.read_bytes()
    _validate_xml(data, "SystemStructureDescription.xsd", "SystemStructure.ssd")
    root = ET.fromstring(data)
    sysel = root.find("ssd:System", NS)
    problems = []
    comps = []
    for c in sysel.findall("ssd:Elements/ssd:Component", NS):
        src = c.get("source", "")
        fmu = (dest / src).resolve()
        if dest.resolve() not in fmu.parents:
            problems.append(f"component {c.get('name')!r}: source {src!r} points outside the archive")
            continue
        params = {}
        for b in c.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            if b.get("source"):
                ssv = (dest / b.get("source")).resolve()
                if dest.resolve() not in ssv.parents or not ssv.is_file():
                    problems.append(f"component {c.get('name')!r}: parameter file {b.get('source')!r} is missing")
                    continue
                params.update(read_ssv(ssv.read_bytes()))
            for ps in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
                params.update(read_ssv(ET.tostring(ps)))
        comps.append(Component(c.get("name"), str(fmu), params))
    conns = tuple(Connection((e.get("startElement"), e.get("startConnector")), (e.get("endElement"), e.get("endConnector")))
                  for e in sysel.findall("ssd:Connections/ssd:Connection", NS))
    de = root.find("ssd:DefaultExperiment", NS)
    start = float(de.get("startTime", 0.0)) if de is not None else 0.0
    stop = float(de.get("stopTime")) if de is not None and de.get("stopTime") else None
    step, algorithm, order = 0.5, Algorithm.GAUSS_SEIDEL, None
    ann = root.find(f"ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation[@type='{ANNOTATION_TYPE}']/auv:Experiment", NS)
    if ann is not None:
        step = float(ann.get("stepSize", step))
        try:
            algorithm = Algorithm.parse(ann.get("algorithm", algorithm.value))
        except ConfigurationError as exc:
            problems.extend(exc.problems)
        if ann.get("order"):
            order = tuple(ann.get("order").split())
    if stop is None:
        problems.append("DefaultExperiment has no stopTime")
    system = System(tuple(comps), conns, order)

    interfaces = {}
    for comp in system.components:
        if Path(comp.fmu).is_file():
            try:
                interfaces[comp.name] = read_interface(comp.fmu)[1]
            except Exception as exc:
                problems.append(f"component {comp.name!r}: cannot read {Path(comp.fmu).name}: {exc}")

    for comp in system.components:
        if Path(comp.fmu).is_file():
            problems += [f"component {comp.name!r}: {p}" for p in check_fmu_integrity(comp.fmu)]
    problems += check_system(system, interfaces)
    if problems:
        raise ConfigurationError(problems, f"SSP {Path(path).name}")
    return system, Experiment(stop_time=stop, start_time=start, step_size=step, algorithm=algorithm)
