"""`--compiled`: every block that has a compiled build runs it instead of its Python FMU.

A compiled twin is `<Name>C.fmu` in the same folder as `<Name>.fmu` (what `fascdf build`
writes: ManipulatorC.fmu beside Manipulator.fmu, ...); its interface is the Python block's.
"""
from __future__ import annotations

from pathlib import Path

from fascdf.errors import UserError
from fascdf.sim.scenario import Scenario


def is_compiled_twin(fmu: Path) -> bool:
    """<Name>C.fmu beside <Name>.fmu: already the compiled build of a block."""
    return fmu.stem.endswith("C") and fmu.with_name(f"{fmu.stem[:-1]}.fmu").is_file()


def compiled_swaps(scenario: Scenario, swaps: dict[str, Path]) -> tuple[dict[str, Path], list[str]]:
    """Every component whose FMU has a compiled twin, swapped for it (components the user
    swapped explicitly keep their FMU), and the components that already run a compiled twin.
    UserError if there is nothing compiled at all."""
    found: dict[str, Path] = {}
    already: list[str] = []
    looked: list[str] = []
    for name, component in scenario.components.items():
        fmu = swaps.get(name, component.fmu)
        if is_compiled_twin(fmu):
            already.append(name)
            continue
        if name in swaps:
            continue
        twin = fmu.with_name(f"{fmu.stem}C.fmu")
        looked.append(str(twin))
        if twin.is_file():
            found[name] = twin
    if not found and not already:
        raise UserError(scenario.path, "--compiled", "no component's FMU has a compiled twin "
                        f"(looked for {', '.join(looked) or 'nothing: every component is swapped'})",
                        "run `fascdf build` (or `fascdf build --fmi 3`), which builds ManipulatorC.fmu, "
                        "CdfObserverC.fmu and FasControllerC.fmu next to the Python FMUs")
    return found, already
