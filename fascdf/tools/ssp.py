"""SSP 1.0 (System Structure and Parameterization) export and import.

`export_ssp` writes a standard .ssp: SystemStructure.ssd (components, connectors,
connections, units, default experiment with the OSP fixed-step annotation that libcosim
reads), the FMUs under resources/, and each component's parameter values as an .ssv
parameter set referenced from the .ssd. The run settings SSP does not carry (what to
record, the indexes, the figures) travel in an annotation of type `org.fascdf.run`, so a
fascdf export runs again with everything; a foreign .ssp gets defaults (record every
output, no indexes). A Model Exchange component's solver settings (solver, rtol, atol,
max_substep, method) travel in its own ssd:Component annotation of type `org.fascdf.solver`
(a fascdf:Solver element with one attribute per setting); a component without it gets the
defaults.
"""
from __future__ import annotations

import atexit
import io
import json
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any

from fascdf.errors import UserError
from fascdf.files import atomic_write
from fascdf.fmi.model import FmuInterface
from fascdf.sim.scenario import Component, Connection, Scenario

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
FASCDF = "urn:fascdf:run-settings"
FASCDF_ANNOTATION = "org.fascdf.run"
FASCDF_SOLVER_ANNOTATION = "org.fascdf.solver"
#: the solver settings' attributes (fascdf.fmi.model_exchange.SolverSettings): text or numbers
_SOLVER_TEXT, _SOLVER_NUMBERS = ("solver", "method"), ("rtol", "atol", "max_substep")
NS = {"ssd": SSD, "ssc": SSC, "ssv": SSV, "osp": OSP, "fascdf": FASCDF}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

_SSP_TYPE = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean", "String": "String"}
_KIND = {"input": "input", "output": "output", "parameter": "parameter", "calculatedParameter": "calculatedParameter"}


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _format(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _unit_definitions(interfaces: dict[str, FmuInterface]) -> ET.Element | None:
    units: dict[str, dict[str, str]] = {}
    for interface in interfaces.values():
        md_units = {u.name: u for u in (interface.model_description.unitDefinitions or [])}
        for var in interface.variables.values():
            if var.unit and var.unit not in units:
                base = md_units.get(var.unit)
                attributes = {}
                if base is not None and base.baseUnit is not None:
                    for key in ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset"):
                        value = getattr(base.baseUnit, key, None)
                        if value not in (None, 0, 0.0) and not (key == "factor" and value == 1.0):
                            attributes[key] = _format(value)
                units[var.unit] = attributes
    if not units:
        return None
    element = ET.Element(_q("ssd", "Units"))
    for name, attributes in sorted(units.items()):
        unit = ET.SubElement(element, _q("ssc", "Unit"), name=name)
        ET.SubElement(unit, _q("ssc", "BaseUnit"), attributes)
    return element


def _parameter_set(name: str, values: dict[str, Any], interface: FmuInterface) -> bytes:
    root = ET.Element(_q("ssv", "ParameterSet"), version="1.0", name=name)
    parameters = ET.SubElement(root, _q("ssv", "Parameters"))
    for key, value in values.items():
        kind = _SSP_TYPE[interface.variables[key].type]
        parameter = ET.SubElement(parameters, _q("ssv", "Parameter"), name=key)
        ET.SubElement(parameter, _q("ssv", kind), value=_format(value))
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def export_ssp(system: Any, out_path: Path) -> Path:
    """Write the assembled system (fascdf.system.System) as an .ssp archive (atomically)."""

    scenario: Scenario = system.scenario
    interfaces: dict[str, FmuInterface] = system.interfaces
    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=scenario.name)
    ssd_system = ET.SubElement(root, _q("ssd", "System"), name=scenario.name)
    elements = ET.SubElement(ssd_system, _q("ssd", "Elements"))
    files: dict[str, bytes] = {}
    sources: dict[Path, str] = {}
    for name, interface in interfaces.items():
        fmu_path = interface.path
        if fmu_path not in sources:
            archive_name = f"resources/{fmu_path.name}"
            while archive_name in files:
                archive_name = f"resources/{name}_{fmu_path.name}"
            sources[fmu_path] = archive_name
            files[archive_name] = fmu_path.read_bytes()
        component = ET.SubElement(elements, _q("ssd", "Component"), name=name, source=sources[fmu_path],
                                  type="application/x-fmu-sharedlibrary")
        connectors = ET.SubElement(component, _q("ssd", "Connectors"))
        parameters = system.parameters[name]
        for var in interface.variables.values():
            if var.causality in ("input", "output") or var.name in parameters:
                kind = "parameter" if var.causality == "parameter" else _KIND.get(var.causality)
                if kind is None:
                    continue
                connector = ET.SubElement(connectors, _q("ssd", "Connector"), name=var.name, kind=kind)
                attributes = {"unit": var.unit} if var.unit and var.type == "Real" else {}
                ET.SubElement(connector, _q("ssc", _SSP_TYPE[var.type]), attributes)
        if parameters:
            ssv_name = f"resources/{name}.ssv"
            files[ssv_name] = _parameter_set(f"{name}_parameters", parameters, interface)
            bindings = ET.SubElement(component, _q("ssd", "ParameterBindings"))
            ET.SubElement(bindings, _q("ssd", "ParameterBinding"), source=ssv_name)
        solver = system.solvers.get(name)
        if solver is not None:
            annotations = ET.SubElement(component, _q("ssd", "Annotations"))
            annotation = ET.SubElement(annotations, _q("ssc", "Annotation"), type=FASCDF_SOLVER_ANNOTATION)
            values = {key: getattr(solver, key) for key in (*_SOLVER_TEXT, *_SOLVER_NUMBERS)}
            ET.SubElement(annotation, _q("fascdf", "Solver"),
                          {key: _format(value) for key, value in values.items() if value is not None})
    connections = ET.SubElement(ssd_system, _q("ssd", "Connections"))
    for c in scenario.connections:
        connection = ET.SubElement(connections, _q("ssd", "Connection"), startElement=c.source[0],
                                   startConnector=c.source[1], endElement=c.target[0], endConnector=c.target[1])
        if c.scale != 1.0:
            transformation = ET.SubElement(connection, _q("ssc", "LinearTransformation"), factor=_format(c.scale))
            del transformation  # the element is the content
    units = _unit_definitions(interfaces)
    if units is not None:
        root.append(units)
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=_format(system.start_time),
                               stopTime=_format(system.stop_time))
    annotations = ET.SubElement(experiment, _q("ssd", "Annotations"))
    osp = ET.SubElement(annotations, _q("ssc", "Annotation"), type="com.opensimulationplatform")
    algorithm = ET.SubElement(osp, _q("osp", "Algorithm"))
    ET.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), baseStepSize=_format(system.step))
    run_settings = {"record": {"signals": scenario.record_signals, "interval": scenario.record_interval},
                    "indexes": scenario.indexes, "figures": scenario.figure_specs,
                    "description": scenario.description}
    ours = ET.SubElement(annotations, _q("ssc", "Annotation"), type=FASCDF_ANNOTATION)
    ET.SubElement(ours, _q("fascdf", "RunSettings")).text = json.dumps(run_settings)
    ET.indent(root)
    files["SystemStructure.ssd"] = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name in sorted(files):
            info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, files[name])
    atomic_write(out_path, buffer.getvalue())
    return out_path


def _typed(element: ET.Element, where: str, field: str) -> Any:
    value = element.get("value")
    tag = element.tag.split("}")[-1]
    try:
        if tag == "Real":
            return float(value)
        if tag in ("Integer", "Enumeration"):
            return int(value)
        if tag == "Boolean":
            return value.strip().lower() in ("true", "1")
        return value
    except (TypeError, ValueError):
        raise UserError(where, field, f"{value!r} is not a valid {tag}") from None


def _parameter_values(root: ET.Element, where: str, field: str) -> dict[str, Any]:
    values = {}
    for parameter in root.iter(_q("ssv", "Parameter")):
        typed = [child for child in parameter if child.get("value") is not None]
        if typed:
            values[parameter.get("name")] = _typed(typed[0], where, f"{field}.{parameter.get('name')}")
    return values


def _solver(component: ET.Element, where: str, name: str) -> dict[str, Any]:
    """A component's solver settings from its org.fascdf.solver annotation ({}: none); the
    values are checked against the FMU later, as a scenario file's are (fascdf.sim.solvers)."""
    settings: dict[str, Any] = {}
    for annotation in component.iterfind(f"{_q('ssd', 'Annotations')}/{_q('ssc', 'Annotation')}"):
        if annotation.get("type") != FASCDF_SOLVER_ANNOTATION:
            continue
        for element in annotation.iter(_q("fascdf", "Solver")):
            for key, value in element.attrib.items():
                if key in _SOLVER_TEXT:
                    settings[key] = value
                elif key in _SOLVER_NUMBERS:
                    try:
                        settings[key] = float(value)
                    except ValueError:
                        raise UserError(where, f"{name}.{FASCDF_SOLVER_ANNOTATION}.{key}", f"{value!r} is not a "
                                        "number", f"give {key} as a decimal number, e.g. 1e-6") from None
    return settings


def load_ssp(path: Path, unpack_dir: Path | None = None) -> Scenario:
    """Read an .ssp (or a folder with SystemStructure.ssd) into a Scenario.

    The FMUs are unpacked to unpack_dir (default: a new temporary folder).
    """
    where = str(path)
    if path.is_dir():
        folder = path
    else:
        if not zipfile.is_zipfile(path):
            raise UserError(where, "", "not an SSP archive (not a zip file)", "give a .ssp file")
        if unpack_dir is None:
            unpack_dir = Path(tempfile.mkdtemp(prefix="fascdf_ssp_"))
            atexit.register(shutil.rmtree, unpack_dir, True)
        folder = unpack_dir
        with zipfile.ZipFile(path) as archive:
            archive.extractall(folder)
    ssd_path = folder / "SystemStructure.ssd"
    if not ssd_path.is_file():
        raise UserError(where, "SystemStructure.ssd", "missing", "an SSP archive has it at its root")
    try:
        root = ET.parse(ssd_path).getroot()
    except ET.ParseError as error:
        raise UserError(where, "SystemStructure.ssd", f"not valid XML ({error})") from None
    system = root.find(_q("ssd", "System"))
    if system is None:
        raise UserError(where, "SystemStructure.ssd", "no ssd:System element")
    components: dict[str, Component] = {}
    for element in system.iterfind(f"{_q('ssd', 'Elements')}/{_q('ssd', 'Component')}"):
        name = element.get("name")
        source = element.get("source")
        if not name or not source:
            raise UserError(where, "ssd:Component", "needs name and source attributes")
        parameters: dict[str, Any] = {}
        for binding in element.iterfind(f"{_q('ssd', 'ParameterBindings')}/{_q('ssd', 'ParameterBinding')}"):
            field = f"{name}.ParameterBinding"
            if binding.get("source"):
                ssv = folder / binding.get("source")
                if not ssv.is_file():
                    raise UserError(where, field, f"parameter set {binding.get('source')} is missing")
                parameters.update(_parameter_values(ET.parse(ssv).getroot(), where, field))
            else:
                parameters.update(_parameter_values(binding, where, field))
        components[name] = Component(name, (folder / source).resolve(), parameters, _solver(element, where, name))
    connections = []
    for element in system.iterfind(f"{_q('ssd', 'Connections')}/{_q('ssd', 'Connection')}"):
        transformation = element.find(_q("ssc", "LinearTransformation"))
        scale = float(transformation.get("factor", 1.0)) if transformation is not None else 1.0
        connections.append(Connection((element.get("startElement"), element.get("startConnector")),
                                      (element.get("endElement"), element.get("endConnector")), scale,
                                      transformation is not None))
    experiment = root.find(_q("ssd", "DefaultExperiment"))
    start = float(experiment.get("startTime", 0.0)) if experiment is not None else 0.0
    stop = float(experiment.get("stopTime", "nan")) if experiment is not None else float("nan")
    step = float("nan")
    settings: dict[str, Any] = {}
    if experiment is not None:
        fixed = experiment.find(f".//{_q('osp', 'FixedStepAlgorithm')}")
        if fixed is not None and fixed.get("baseStepSize"):
            step = float(fixed.get("baseStepSize"))
        for element in experiment.iter(_q("fascdf", "RunSettings")):
            if element.text:
                settings = json.loads(element.text)
    record = settings.get("record", {})
    return Scenario(path=path, name=root.get("name") or path.stem, description=settings.get("description", ""),
                    components=components, connections=connections, start_time=start, stop_time=stop,
                    step=step, record_signals=record.get("signals", ["*"]),
                    record_interval=int(record.get("interval", 1)), indexes=settings.get("indexes", {}),
                    figure_specs=settings.get("figures", []))
