"""The compiled FMUs as files: standard-compliant, interfaces textually identical to the
pythonfmu twins, no Python anywhere, reproducible, and rebuildable from their own sources/.

Six FMUs (ManipulatorC, CdfObserverC, FasControllerC; FMI 2 and FMI 3), built once per
session by conftest.compiled_dirs with fascdf.tools.build.compiled. The binaries are read
with a small ELF parser (below) rather than binutils, so the checks need no extra tool.
"""
from __future__ import annotations

import hashlib
import re
import shutil
import struct
import subprocess
import uuid
import zipfile
from pathlib import Path

import numpy as np
import pytest
from compiled_support import BLOCKS, REPO, drive, have_compiler
from fmpy import read_model_description
from fmpy.model_description import read_build_description
from fmpy.validation import validate_fmu

from fascdf.tools.build import compiled, targets
from fascdf.tools.build.archive import FIXED_ZIP_TIME, zip_bytes

VERSIONS = (2, 3)
CASES = [(version, block) for version in VERSIONS for block in BLOCKS]
IDS = [f"fmi{version}-{block}C" for version, block in CASES]
#: Identical in both twins; ModelVariables and ModelStructure are the twin's plus Model Exchange
#: (interface_with_model_exchange).
SECTIONS = ("UnitDefinitions", "LogCategories")
SUBPROCESS_TIMEOUT = 300


pytestmark = pytest.mark.skipif(not have_compiler(), reason="no C compiler ($CC or cc)")


def fmu_of(compiled_dirs: dict[int, Path], version: int, block: str) -> Path:
    return compiled_dirs[version] / f"{block}C.fmu"


def binary_name(version: int, block: str) -> str:
    return f"binaries/{compiled.PLATFORM[version]}/{block}C.so"


def binary_names(version: int, block: str) -> set[str]:
    """Every platform's binary the session's default build holds (each platform whose compiler is here)."""
    built, _ = targets.plan_targets(version)
    return {f"binaries/{target.folder(version)}/{block}C{target.suffix}" for target, _ in built}


def model_description_text(fmu: Path) -> str:
    with zipfile.ZipFile(fmu) as archive:
        return archive.read("modelDescription.xml").decode()


def section(xml: str, tag: str) -> str:
    return xml[xml.index(f"<{tag}"):xml.index(f"</{tag}>")]


# --------------------------------------------------------------------------------------
# A minimal ELF64 reader: the dynamic section's NEEDED entries and the dynamic symbols
# --------------------------------------------------------------------------------------
def elf_dynamic(data: bytes) -> tuple[list[str], set[str], set[str]]:
    """(NEEDED libraries, defined global functions, undefined symbols) of an ELF64 little-endian
    shared object."""
    assert data[:4] == b"\x7fELF" and data[4] == 2 and data[5] == 1, "not an ELF64 little-endian file"
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + k * shentsize) for k in range(shnum)]
    # (name, type, flags, addr, offset, size, link, info, addralign, entsize)
    dynsym = next(s for s in sections if s[1] == 11)          # SHT_DYNSYM
    dynamic = next(s for s in sections if s[1] == 6)          # SHT_DYNAMIC
    strings = sections[dynsym[6]]                             # its string table

    def text(offset: int) -> str:
        start = strings[4] + offset
        return data[start:data.index(b"\0", start)].decode()

    needed = []
    for k in range(dynamic[5] // 16):
        tag, value = struct.unpack_from("<qQ", data, dynamic[4] + 16 * k)
        if tag == 1:  # DT_NEEDED
            needed.append(text(value))
    defined, undefined = set(), set()
    for k in range(dynsym[5] // 24):
        name, info, _, shndx, _, _ = struct.unpack_from("<IBBHQQ", data, dynsym[4] + 24 * k)
        if not name:
            continue
        if shndx == 0:
            undefined.add(text(name))
        elif info >> 4 == 1 and info & 0xF == 2:  # STB_GLOBAL, STT_FUNC
            defined.add(text(name))
    return needed, defined, undefined


def declared_api(version: int) -> set[str]:
    """Every function the standard header declares (the FMUs offer Co-Simulation and Model Exchange)."""
    header = (REPO / "c" / "include" / f"fmi{version}" / f"fmi{version}Functions.h").read_text()
    return set(re.findall(rf"^\s*FMI{version}_Export\s+fmi{version}\w+TYPE\s+(fmi{version}\w+);", header, re.M))


def structure_entries(xml: str) -> list[tuple[str, str, set[str]]]:
    """(element, index or value reference, dependencies) of every ModelStructure entry, in order."""
    body = section(xml, "ModelStructure")
    entries, current = [], ""
    for line in body.splitlines():
        opened = re.match(r"\s*<(Outputs|Derivatives|InitialUnknowns)>", line)
        if opened:
            current = opened.group(1)
        entry = re.match(r'\s*<(\w+) (?:index|valueReference)="(\d+)" dependencies="([^"]*)"/>', line)
        if entry:
            entries.append((current or entry.group(1), entry.group(2), set(entry.group(3).split())))
    return entries


# ======================================================================================
# Standard compliance and the interface
# ======================================================================================
@pytest.mark.parametrize("version, block", CASES, ids=IDS)
def test_validate_fmu_reports_no_problem(compiled_dirs: dict[int, Path], version: int, block: str) -> None:
    assert validate_fmu(str(fmu_of(compiled_dirs, version, block))) == []


@pytest.mark.parametrize("version, block", CASES, ids=IDS)
def test_interface_text_identical_to_pythonfmu(compiled_dirs: dict[int, Path], python_dirs: dict[int, Path],
                                               version: int, block: str) -> None:
    c_xml = model_description_text(fmu_of(compiled_dirs, version, block))
    py_xml = model_description_text(python_dirs[version] / f"{block}.fmu")
    for tag in SECTIONS:
        assert section(c_xml, tag) == section(py_xml, tag), tag
    # The twin's variables, character for character, then the Model Exchange locals (states that
    # are no output, state derivatives): the Co-Simulation interface is the twin's.
    c_variables, py_variables = section(c_xml, "ModelVariables"), section(py_xml, "ModelVariables")
    # but for fascdf's annotation of an output whose Model Exchange feedthrough Co-Simulation
    # does not have (the observer's y_dot_hat from y: docs/paper-notes.md C7)
    annotation = re.compile(r"\n\t\t\t<Annotations>\n\t\t\t\t<(?:Tool name|Annotation type)=\"fascdf\">\n"
                            r"\t\t\t\t\t<CoSimulationDependencies>[^<]*</CoSimulationDependencies>\n"
                            r"\t\t\t\t</(?:Tool|Annotation)>\n\t\t\t</Annotations>")
    annotated = annotation.findall(c_variables)
    assert len(annotated) == (1 if block == "CdfObserver" else 0)
    c_variables = annotation.sub("", c_variables)
    if version == 3:   # the FMI 3 element had no children but the annotation
        c_variables = re.sub(r'(<Float64 name="y_dot_hat"[^>]*)>\n\t\t</Float64>', r"\1/>", c_variables)
    assert c_variables.startswith(py_variables)
    extra = c_variables[len(py_variables):]
    assert extra.count('causality="local"') == len(re.findall(r'<(?:ScalarVariable|Float64) ', extra)) > 0
    # The structure: the same outputs with the twin's dependencies plus the continuous states
    # they are computed from in Model Exchange; the twin's initial unknowns first.
    c_entries, py_entries = structure_entries(c_xml), structure_entries(py_xml)
    outputs = {"Outputs", "Output"}
    c_outputs = [e for e in c_entries if e[0] in outputs]
    py_outputs = [e for e in py_entries if e[0] in outputs]
    assert [e[1] for e in c_outputs] == [e[1] for e in py_outputs] and c_outputs
    assert all(p[2] <= c[2] for c, p in zip(c_outputs, py_outputs))
    py_initial = [e for e in py_entries if e[0] not in outputs]
    c_initial = [e for e in c_entries if e[0] in {"InitialUnknowns", "InitialUnknown"}]
    assert c_initial[:len(py_initial)] == py_initial
    experiment = re.compile(r"<DefaultExperiment[^>]*>")
    assert experiment.search(c_xml).group() == experiment.search(py_xml).group()
    for flag in ('needsExecutionTool="false"', 'canHandleVariableCommunicationStepSize="true"',
                 f'modelName="{block}C"', f'modelIdentifier="{block}C"', f'fmiVersion="{version}.0"'):
        assert flag in c_xml
    assert "generationDateAndTime" not in c_xml


@pytest.mark.parametrize("version, block", CASES, ids=IDS)
def test_interface_as_fmpy_reads_it(compiled_dirs: dict[int, Path], python_dirs: dict[int, Path], version: int,
                                    block: str) -> None:
    """The same variables, value references, types, units, starts and structure, parsed."""
    c = read_model_description(str(fmu_of(compiled_dirs, version, block)))
    py = read_model_description(str(python_dirs[version] / f"{block}.fmu"))

    def rows(md: object) -> list[tuple]:
        return [(v.name, v.valueReference, v.causality, v.variability, v.initial, v.type, v.unit, v.start,
                 v.description, [d.start for d in getattr(v, "dimensions", [])]) for v in md.modelVariables]

    def structure(unknowns: list) -> list[tuple]:
        return [(u.variable.name, [d.name for d in (u.dependencies or [])]) for u in unknowns]

    assert rows(c)[:len(rows(py))] == rows(py) and len(rows(py)) > 10
    assert {v.causality for v in c.modelVariables[len(py.modelVariables):]} == {"local"}
    assert [u.variable.name for u in c.outputs] == [u.variable.name for u in py.outputs] and c.outputs
    assert all(set(p[1]) <= set(q[1]) for q, p in zip(structure(c.outputs), structure(py.outputs)))
    assert structure(c.initialUnknowns)[:len(py.initialUnknowns)] == structure(py.initialUnknowns)
    assert c.modelExchange is not None and c.coSimulation is not None and py.modelExchange is None
    assert (c.description, c.author, c.variableNamingConvention) == (py.description, py.author, "structured")


# ======================================================================================
# The archive, the token, the sources
# ======================================================================================
@pytest.mark.parametrize("version, block", CASES, ids=IDS)
def test_archive_layout_and_token(compiled_dirs: dict[int, Path], version: int, block: str) -> None:
    fmu = fmu_of(compiled_dirs, version, block)
    identifier = compiled.block_named(f"{block}C")
    with zipfile.ZipFile(fmu) as archive:
        infos = archive.infolist()
        names = [i.filename for i in infos]
        binaries = [archive.read(name) for name in sorted(binary_names(version, block))]
        token_header = archive.read("sources/fmu_token.h")
    assert names == sorted(names) and all(i.date_time == FIXED_ZIP_TIME for i in infos)
    expected = {"modelDescription.xml", *binary_names(version, block), "sources/buildDescription.xml",
                "sources/fmu_token.h", *(f"sources/{n}" for n in compiled.shipped_sources(identifier, version))}
    assert set(names) == expected
    assert not any("python" in n.lower() or n.startswith("resources/") for n in names)
    md = read_model_description(str(fmu))
    token = md.guid
    assert str(uuid.UUID(token)) == token == compiled.model_token(identifier, version)
    assert f'"{token}"'.encode() in token_header and all(token.encode() in binary for binary in binaries)
    configurations = read_build_description(str(fmu), validate=True)  # the FMI 3.0 schema
    assert [c.modelIdentifier for c in configurations] == [f"{block}C"]
    listed = configurations[0].sourceFileSets[0].sourceFiles
    assert listed == sorted(n[len("sources/"):] for n in names if n.startswith("sources/") and n.endswith(".c"))
    xml = model_description_text(fmu)
    if version == 2:  # FMI 2 lists the sources in the model description as well (ModelExchange, CoSimulation)
        assert re.findall(r'<File name="([^"]+)"/>', xml) == listed + listed
    else:
        assert "<SourceFiles>" not in xml


@pytest.mark.parametrize("version, block", CASES, ids=IDS)
def test_binary_has_no_python_and_exports_the_api(compiled_dirs: dict[int, Path], version: int, block: str) -> None:
    with zipfile.ZipFile(fmu_of(compiled_dirs, version, block)) as archive:
        needed, defined, undefined = elf_dynamic(archive.read(binary_name(version, block)))
    assert set(needed) <= {"libm.so.6", "libc.so.6"}, needed
    assert not any("python" in n.lower() for n in needed)
    assert not {s for s in undefined if s.startswith(("Py", "_Py"))}, undefined
    api = declared_api(version)
    assert len(api) == (44 if version == 2 else 75)
    assert defined == api, (defined ^ api)


def test_builds_are_byte_reproducible(compiled_dirs: dict[int, Path], tmp_path: Path) -> None:
    """FMI 2 here; FMI 3's rebuild is test_command_line_builds_fmi3's (the command line builds
    with build_all_compiled too, byte-compared with the session's build): one rebuild of the
    FMI 3 blocks (their three platforms) instead of two."""
    again = compiled.build_all_compiled(tmp_path / "again2", 2)
    for path in again:
        assert path.read_bytes() == (compiled_dirs[2] / path.name).read_bytes(), path.name
    before = {p.name: p.read_bytes() for p in (tmp_path / "again2").iterdir()}
    compiled.build_compiled(compiled.COMPILED_BLOCKS[0], tmp_path / "again2", 2)  # overwrite in place
    assert {p.name: p.read_bytes() for p in (tmp_path / "again2").iterdir()} == before  # no temp left


HAND_FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-ffp-contract=off", "-fvisibility=hidden")


@pytest.mark.parametrize("version, block", CASES, ids=IDS)
def test_rebuilt_from_its_own_sources_gives_the_same_numbers(compiled_dirs: dict[int, Path], tmp_path: Path,
                                                            version: int, block: str) -> None:
    """sources/ alone, compiled by hand as docs/use-in-modelica-and-simulink-tools.md says
    (cc -shared -fPIC -O2 -std=c99 -ffp-contract=off -fvisibility=hidden sources/*.c -lm), gives
    a binary that computes the same numbers bit for bit; with the build's own flags it is the
    shipped binary byte for byte."""
    fmu = fmu_of(compiled_dirs, version, block)
    with zipfile.ZipFile(fmu) as archive:
        entries = {i.filename: archive.read(i) for i in archive.infolist()}
    sources = tmp_path / "sources"
    sources.mkdir()
    for name, data in entries.items():
        if name.startswith("sources/"):
            (sources / name[len("sources/"):]).write_bytes(data)
    listed = read_build_description(str(fmu))[0].sourceFileSets[0].sourceFiles
    cc = compiled.find_compiler()
    for flags, target in ((compiled.LIBRARY_FLAGS, "exact.so"), (HAND_FLAGS, "by_hand.so")):
        done = subprocess.run([*cc, *flags, *listed, "-o", f"../{target}", "-lm"], cwd=sources,
                              capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT)
        assert done.returncode == 0, done.stderr
    assert (tmp_path / "exact.so").read_bytes() == entries[binary_name(version, block)]
    rebuilt = tmp_path / f"{block}C.fmu"
    rebuilt.write_bytes(zip_bytes({**entries, binary_name(version, block): (tmp_path / "by_hand.so").read_bytes()}))
    inputs = {"Manipulator": lambda t: {"u": 0.3 * np.sin(t)},
              "CdfObserver": lambda t: {"y": 0.5 * np.cos(t), "u": 0.3 * np.sin(t)},
              "FasController": lambda t: {"y": 0.5 * np.cos(t), "z2_hat": 0.1, "d1_hat": -0.2}}[block]
    outputs = {"Manipulator": ["y", "y_dot", "d1"], "CdfObserver": ["z2_hat", "d1_hat", "y_dot_hat"],
               "FasController": ["u", "beta"]}[block]
    steps = [(k * 1e-3, 1e-3) for k in range(500)]
    shipped = drive(fmu, tmp_path / "a", {}, steps, inputs, outputs)
    again = drive(rebuilt, tmp_path / "b", {}, steps, inputs, outputs)
    assert np.array_equal(shipped, again) and np.abs(shipped).max() > 0.01


# ======================================================================================
# Build errors
# ======================================================================================
def test_missing_compiler_is_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(RuntimeError, match="C compiler not found"):
        compiled.build_all_compiled(tmp_path / "out", 3)
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_compile_error_reports_compiler_stderr(compiled_dirs: dict[int, Path], tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    broken = tmp_path / "tree"  # a project root whose observer_fmu/c/ does not compile
    shutil.copytree(REPO / "observer_fmu" / "c", broken / "observer_fmu" / "c")
    core = broken / "observer_fmu" / "c" / "observer_core.c"
    core.write_text(core.read_text() + "\nint unused_and_broken(void) { return undeclared_symbol; }\n")
    monkeypatch.setattr(compiled, "PROJECT_ROOT", broken)
    out = tmp_path / "out"
    out.mkdir()
    previous = out / "CdfObserverC.fmu"
    shutil.copy(compiled_dirs[2] / "CdfObserverC.fmu", previous)
    failed = r"(?s)compiling CdfObserverC\.so for x86_64-linux \(FMI 2\) failed.*undeclared_symbol"
    with pytest.raises(RuntimeError, match=failed):
        compiled.build_compiled(compiled.block_named("CdfObserverC"), out, 2)
    assert hashlib.sha256(previous.read_bytes()).digest() == \
        hashlib.sha256((compiled_dirs[2] / "CdfObserverC.fmu").read_bytes()).digest()
    assert sorted(p.name for p in out.iterdir()) == ["CdfObserverC.fmu"]  # nothing half-written


def test_command_line_builds_fmi3(tmp_path: Path, compiled_dirs: dict[int, Path]) -> None:
    """Also FMI 3's check of test_builds_are_byte_reproducible: the same bytes rebuilt."""
    assert compiled.main(["--out", str(tmp_path), "--fmi", "3"]) == 0
    for block in BLOCKS:
        assert (tmp_path / f"{block}C.fmu").read_bytes() == fmu_of(compiled_dirs, 3, block).read_bytes()
