"""The shape of the code base: layers, import cycles, module sizes, lint.

- fascdf is layered: base (errors, files) < fmi < sim < tools < cli (explore beside it). A module imports only
  from its own layer or the layers below it, at module level or inside a function.
- The FMU-side packages (fascdf_common and the blocks) are bundled into FMUs without fascdf:
  they never import it.
- No import cycle among fascdf's modules, lazy imports included.
- Every module imports in a fresh interpreter.
- No module of the project is over 600 lines.
- `ruff check .` is clean (configured in pyproject.toml).
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LAYERS = {"base": 0, "fmi": 1, "sim": 2, "tools": 3, "cli": 4}
FMU_SIDE = ("fascdf_common", "plant_fmu", "observer_fmu", "controller_fmu", "rig_fmu")
MAX_LINES = 600


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def fascdf_modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted((ROOT / "fascdf").rglob("*.py"))}


def layer(module: str) -> int:
    parts = module.split(".")
    if len(parts) == 1:               # the package itself: __init__ (version only)
        return LAYERS["base"]
    if parts[1] in ("errors", "files"):
        return LAYERS["base"]
    if parts[1] in ("__main__", "cli", "explore"):   # explore: the browser's front end, beside the CLI
        return LAYERS["cli"]
    return LAYERS[parts[1]]


def imported(path: Path, package: str) -> set[str]:
    """Every module of `package` that `path` imports, anywhere in the file."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == package or node.module.startswith(package + "."):
                names.add(node.module)
                names.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name == package or a.name.startswith(package + "."))
    return names


def import_graph() -> dict[str, set[str]]:
    modules = fascdf_modules()
    return {name: {m for m in imported(path, "fascdf") if m in modules and m != name}
            for name, path in modules.items()}


def test_layers_import_only_downwards() -> None:
    upward = [f"{a} imports {b}" for a, targets in import_graph().items() for b in targets if layer(b) > layer(a)]
    assert upward == []


def test_fmu_side_packages_never_import_fascdf() -> None:
    offenders = [f"{p.relative_to(ROOT)} imports {sorted(imported(p, 'fascdf'))}"
                 for package in FMU_SIDE for p in sorted((ROOT / package).rglob("*.py")) if imported(p, "fascdf")]
    assert offenders == []


def test_no_import_cycle() -> None:
    graph = import_graph()
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for target in sorted(graph[node]):
            if state.get(target) == 1:
                cycles.append(path[path.index(target):] + [target] if target in path else [node, target])
            elif target not in state:
                visit(target, [*path, target])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert cycles == []


def test_every_module_imports_in_a_fresh_interpreter() -> None:
    names = [n for n in fascdf_modules() if not n.endswith("__main__")]
    code = "import importlib, sys\nfor name in sys.argv[1:]:\n    importlib.import_module(name)\nprint('ok')"
    done = subprocess.run([sys.executable, "-c", code, *names], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]


def test_no_module_over_600_lines() -> None:
    tracked = subprocess.run(["git", "ls-files", "*.py"], cwd=ROOT, capture_output=True, text=True)
    paths = tracked.stdout.split() if tracked.returncode == 0 else \
        [str(p.relative_to(ROOT)) for p in ROOT.rglob("*.py")]
    long = {p: n for p in paths if not p.startswith("tests/")
            and (n := len((ROOT / p).read_text().splitlines())) > MAX_LINES}
    assert long == {}


def test_ruff_is_clean() -> None:
    """ruff is a test dependency (pyproject.toml); its configuration is in pyproject.toml too."""
    done = subprocess.run([sys.executable, "-m", "ruff", "check", "."], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stdout[-4000:]
