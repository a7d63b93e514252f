"""Where scenarios and FMUs are found, whatever the current folder.

A scenario name (`fascdf run paper_sim_d2`) is looked up, in this order:
1. as a path, relative to the current folder (`my.toml`, `runs/x.ssp`; `.toml` may be left out);
2. as NAME.toml in each folder of the environment variable FASCDF_SCENARIO_PATH
   (folders separated by `:`, `;` on Windows);
3. as NAME.toml in the project's `scenarios/` (the folder fascdf is installed from, `pip install -e`).

An FMU reference in a scenario (`fmu = ...`, `--swap plant=...`) is a path relative to the
file that gives it (or to the current folder, for --swap), an absolute path, or
`{fmus}/NAME.fmu`: the project's built FMUs, in FASCDF_FMU_DIR if it is set, else in
`<project>/fmus/`, where `fascdf build` writes them. The paper scenarios name their FMUs this
way, so a copy of one runs from any folder.
"""
from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

from fascdf.errors import UserError

#: the project folder: the clone fascdf is installed from (None for an install without one)
PROJECT_ROOT = Path(__file__).resolve().parents[2]
FMUS_PREFIX = "{fmus}/"
SCENARIO_PATH_VARIABLE = "FASCDF_SCENARIO_PATH"
FMU_DIR_VARIABLE = "FASCDF_FMU_DIR"


def project_scenarios() -> Path | None:
    folder = PROJECT_ROOT / "scenarios"
    return folder if (PROJECT_ROOT / "pyproject.toml").is_file() and folder.is_dir() else None


def project_fmu_dir() -> Path | None:
    """Where `{fmus}/` points and `fascdf build` writes: FASCDF_FMU_DIR, else <project>/fmus."""
    configured = os.environ.get(FMU_DIR_VARIABLE, "").strip()
    if configured:
        return Path(configured).expanduser().resolve()
    return PROJECT_ROOT / "fmus" if (PROJECT_ROOT / "pyproject.toml").is_file() else None


def resolve_fmu_reference(text: str, base_folder: Path, where: str, field_name: str) -> Path:
    """The FMU a scenario names: `{fmus}/X.fmu`, an absolute path, or one relative to base_folder."""
    if text.startswith(FMUS_PREFIX):
        folder = project_fmu_dir()
        if folder is None:
            raise UserError(where, field_name, f"{text!r} names the project's built FMUs, but fascdf is not "
                            "installed from a project folder", f"set {FMU_DIR_VARIABLE} to the folder that holds "
                            "the FMUs (where `fascdf build --out` wrote them)")
        return folder / text[len(FMUS_PREFIX):]
    return (base_folder / Path(text).expanduser()).resolve()


def scenario_folders() -> list[Path]:
    """The folders a scenario name is looked up in, in order (FASCDF_SCENARIO_PATH, then the project's)."""
    folders = [Path(item).expanduser() for item in os.environ.get(SCENARIO_PATH_VARIABLE, "").split(os.pathsep)
               if item.strip()]
    project = project_scenarios()
    if project is not None:
        folders.append(project)
    unique: list[Path] = []
    for folder in folders:
        if folder.resolve() not in [f.resolve() for f in unique]:
            unique.append(folder)
    return unique


def find_named_scenario(name: str, exclude: Path | None = None) -> Path | None:
    """NAME (or NAME.toml) in the scenario folders; None if no folder has it."""
    file_name = name if name.endswith(".toml") else f"{name}.toml"
    for folder in scenario_folders():
        candidate = folder / file_name
        if candidate.is_file() and (exclude is None or candidate.resolve() != exclude.resolve()):
            return candidate
    return None


def resolve_scenario(text: str) -> Path:
    """The scenario file (or SSP) that `text` names: a path, or a name on the search path."""
    path = Path(text).expanduser()
    if path.exists():
        return path
    if path.suffix != ".toml" and path.with_suffix(".toml").is_file():
        return path.with_suffix(".toml")
    if path.name == text and (found := find_named_scenario(text)) is not None:
        return found
    searched = ", ".join(str(f) for f in scenario_folders()) or f"none: set {SCENARIO_PATH_VARIABLE}"
    raise UserError(text, "", f"no such file, and no scenario of that name (searched {searched})",
                    "`fascdf scenarios` lists the scenarios; or give the path to a .toml or .ssp file")


@dataclass(frozen=True)
class ScenarioEntry:
    name: str
    path: Path
    description: str
    shadowed_by: Path | None   # a scenario of the same name earlier on the search path


def list_scenarios() -> list[ScenarioEntry]:
    """Every scenario on the search path, with its description (or why it cannot be read)."""
    entries: list[ScenarioEntry] = []
    first: dict[str, Path] = {}
    for folder in scenario_folders():
        for path in sorted(folder.glob("*.toml")):
            try:
                data = tomllib.loads(path.read_text(encoding="utf-8"))
                description = str(data.get("description", "")).strip() or "(no description)"
            except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
                description = f"(unreadable: {' '.join(str(error).split())[:80]})"
            entries.append(ScenarioEntry(path.stem, path, description, first.get(path.stem)))
            first.setdefault(path.stem, path)
    return entries
