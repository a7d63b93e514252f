"""The OPC UA node map: where each rig-interface variable lives in a rig's address space.

A TOML file (rig_fmu/opcua_nodes.toml is the emulator's, the default) with the rig's
namespace URI, a [variables] table (rig-interface variable -> node) and a [methods] table
(the object the methods are called on, and the configure, step and stop methods). A node
is a NodeId string ("ns=2;s=Rig.y", "nsu=urn:x;s=Rig.y", "i=2258") or a browse path from
the Objects folder ("Rig/y": names in the map's namespace unless written "3:Name").

Also the layout of the Double arrays the emulator's methods and its `state` variable carry
(STATE_FIELDS). Pure Python (tomllib), no asyncua: bundled in the RigInterface FMU. tomllib
is imported only to read a map: the FMU runs in CPython 3.10 too (no tomllib there), where the
UDP link works and an OPC UA node map is a NodeMapError saying to use 3.11 or later.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

DEFAULT_NODE_MAP = Path(__file__).resolve().with_name("opcua_nodes.toml")

#: Rig-interface variables a map may name; u, y and y_dot are required.
VARIABLES = ("u", "y", "y_dot", "d1", "d2", "time", "step", "status", "state")
REQUIRED_VARIABLES = ("u", "y", "y_dot")
METHODS = ("object", "configure", "step", "stop")

#: The Double array of a state (the `state` variable, the Step, Stop and Configure results).
STATE_FIELDS = ("step", "time", "y", "y_dot", "d1", "d2", "u_applied", "command", "status", "dwell")
S_STEP, S_TIME, S_Y, S_Y_DOT, S_D1, S_D2, S_U_APPLIED, S_COMMAND, S_STATUS, S_DWELL = range(len(STATE_FIELDS))

OBJECTS_FOLDER = "i=85"   # the standard Objects folder, where browse paths start
_NODE_ID = re.compile(r"^(ns=\d+;|nsu=[^;]+;)?[isgb]=.+$")


class NodeMapError(ValueError):
    """A node map that cannot be used; the message names the file, the entry and the fix."""


@dataclass(frozen=True)
class NodeRef:
    """One node: a NodeId string, or a browse path (names, each with an optional "N:" prefix)."""

    text: str

    @property
    def is_node_id(self) -> bool:
        return bool(_NODE_ID.match(self.text))

    def path_elements(self, namespace_index: int) -> list[str]:
        """The browse path as qualified names "N:Name" (namespace_index where none is given)."""
        out = []
        for name in self.text.strip("/").split("/"):
            out.append(name if re.match(r"^\d+:", name) else f"{namespace_index}:{name}")
        return out


@dataclass(frozen=True)
class NodeMap:
    source: str
    namespace: str
    variables: dict[str, NodeRef]
    methods: dict[str, NodeRef]

    def variable(self, name: str) -> NodeRef | None:
        return self.variables.get(name)

    def method(self, name: str) -> NodeRef | None:
        return self.methods.get(name)


def _refs(table: object, allowed: tuple[str, ...], where: str) -> dict[str, NodeRef]:
    if not isinstance(table, dict):
        raise NodeMapError(f"{where} must be a table of name = \"node\" entries")
    out = {}
    for name, value in table.items():
        if name not in allowed:
            raise NodeMapError(f"{where}.{name} is not known; use one of {', '.join(allowed)}")
        if not isinstance(value, str) or not value.strip() or value.strip() != value:
            raise NodeMapError(f"{where}.{name} must be a NodeId (\"ns=2;s=Rig.y\") or a browse path "
                               f"(\"Rig/y\"), got {value!r}")
        if not _NODE_ID.match(value) and ("=" in value or "//" in value):
            raise NodeMapError(f"{where}.{name} = {value!r} is neither a NodeId (ns=N;s=..., nsu=URI;i=..., "
                               f"i=N) nor a browse path (Name/Name)")
        out[name] = NodeRef(value)
    return out


def parse_node_map(text: str, source: str) -> NodeMap:
    """A node map from TOML text; NodeMapError names the file (source) and the entry."""
    try:
        import tomllib
    except ModuleNotFoundError:  # CPython 3.10
        raise NodeMapError(f"node map {source}: reading it needs Python 3.11 or later (tomllib); run the FMU "
                           "in one (FASCDF_PYTHON names it in a native tool)") from None
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise NodeMapError(f"node map {source}: not valid TOML ({error})") from None
    where = f"node map {source}:"
    unknown = set(document) - {"namespace", "variables", "methods"}
    if unknown:
        raise NodeMapError(f"{where} unknown entry {sorted(unknown)[0]!r}; the entries are namespace, "
                           f"[variables] and [methods]")
    namespace = document.get("namespace")
    if not isinstance(namespace, str) or not namespace.strip():
        raise NodeMapError(f"{where} namespace must be the rig's namespace URI, e.g. namespace = \"urn:fascdf:rig\"")
    variables = _refs(document.get("variables", {}), VARIABLES, f"{where} variables")
    missing = [name for name in REQUIRED_VARIABLES if name not in variables]
    if missing:
        raise NodeMapError(f"{where} variables.{missing[0]} is missing (u, y and y_dot are required)")
    methods = _refs(document.get("methods", {}), METHODS, f"{where} methods")
    calls = [name for name in ("configure", "step", "stop") if name in methods]
    if calls and "object" not in methods and any(methods[n].is_node_id for n in calls):
        raise NodeMapError(f"{where} methods.object is missing: a method given as a NodeId needs the "
                           f"object it is called on (a browse path's parent is used otherwise)")
    return NodeMap(source, namespace, variables, methods)


def load_node_map(path: str | Path | None) -> NodeMap:
    """The node map in path (None or "": the emulator's, rig_fmu/opcua_nodes.toml)."""
    target = DEFAULT_NODE_MAP if path in (None, "") else Path(path)
    try:
        text = target.read_text(encoding="utf-8")
    except OSError as error:
        raise NodeMapError(f"node map {target}: cannot read it ({error.strerror}); give node_map the path of "
                           f"a TOML node map, or leave it empty for the emulator's") from None
    return parse_node_map(text, str(target))


def method_object(node_map: NodeMap, method: str) -> NodeRef | None:
    """The object a method is called on: methods.object, else the browse path's parent."""
    if "object" in node_map.methods:
        return node_map.methods["object"]
    ref = node_map.methods.get(method)
    if ref is None or ref.is_node_id:
        return None
    if "/" not in ref.text.strip("/"):
        return NodeRef(OBJECTS_FOLDER)   # a method right under Objects
    return NodeRef(ref.text.strip("/").rsplit("/", 1)[0])
