"""Fresh virtual environments of CPython 3.10 to 3.13 with only fmpy, numpy and scipy (no
fascdf), in which tests/test_relocatable.py runs the Python FMUs.

`python tests/python_versions.py` (run by .ci/run) makes the missing ones from the
interpreters found here (pyenv's, else pythonX.Y on PATH), once: they stay in a cache folder
outside the work tree ($FASCDF_PYTHONS_CACHE; as root /var/cache/fascdf-pythons, readable by
the other users the tests run FMUs as; else ~/.cache/fascdf-pythons), and an environment is
made again only when REQUIREMENTS change. Standard library only: it runs before fascdf is
installed.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

VERSIONS = ("3.10", "3.11", "3.12", "3.13")
#: The outputs of every version are compared with these.
REFERENCE = "3.11"
#: The same releases in every environment (the newest numpy and scipy with wheels for all four
#: versions), so that a difference between two environments is the Python version's.
REQUIREMENTS = ("fmpy==0.3.32", "numpy==2.2.6", "scipy==1.15.3")
READY_MARKER = "fascdf-ready.txt"
PIP_TIMEOUT = 1800


def cache_folder() -> Path:
    configured = os.environ.get("FASCDF_PYTHONS_CACHE")
    if configured:
        return Path(configured)
    if os.geteuid() == 0:
        return Path("/var/cache/fascdf-pythons")
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "fascdf-pythons"


def environment(version: str) -> Path:
    return cache_folder() / version


def python_of(version: str) -> Path:
    """The environment's python executable (what FASCDF_PYTHON names in the tests)."""
    return environment(version) / "bin" / "python"


def _release(path: Path) -> tuple[int, ...]:
    return tuple(int(part) for part in re.findall(r"\d+", path.parts[-3]))


def base_interpreter(version: str) -> Path | None:
    """CPython `version`: pyenv's newest X.Y.* build, else a pythonX.Y on PATH (not a pyenv shim,
    which runs only the version pyenv selects)."""
    root = Path(os.environ.get("PYENV_ROOT") or Path.home() / ".pyenv")
    builds = sorted(root.glob(f"versions/{version}.*/bin/python{version}"), key=_release)
    if builds:
        return builds[-1]
    on_path = shutil.which(f"python{version}")
    return Path(on_path) if on_path and "/shims/" not in on_path else None


def is_ready(version: str) -> bool:
    marker = environment(version) / READY_MARKER
    return marker.is_file() and marker.read_text() == "\n".join(REQUIREMENTS) and python_of(version).exists()


def missing_reason(version: str) -> str | None:
    """None if the environment of `version` is ready; else what is missing and how to make it."""
    if is_ready(version):
        return None
    if base_interpreter(version) is None:
        return (f"no CPython {version} here (neither pyenv's versions/{version}.* nor python{version} on PATH): "
                f"install it (pyenv install {version}) and run `python tests/python_versions.py`")
    return (f"no environment of CPython {version} with {', '.join(REQUIREMENTS)} in {environment(version)}: run "
            f"`python tests/python_versions.py` (.ci/run does; pip installs those packages)")


def prepare(version: str) -> str:
    """Make the environment of `version` if it is not ready; a line saying what was done."""
    if is_ready(version):
        return f"{version}: ready in {environment(version)}"
    base = base_interpreter(version)
    if base is None:
        return f"{version}: skipped, {missing_reason(version)}"
    folder = environment(version)
    folder.parent.mkdir(parents=True, exist_ok=True)
    steps = [[str(base), "-m", "venv", "--clear", str(folder)],
             [str(python_of(version)), "-m", "pip", "install", "-q", *REQUIREMENTS]]
    for step in steps:
        done = subprocess.run(step, capture_output=True, text=True, timeout=PIP_TIMEOUT, check=False)
        if done.returncode != 0:
            return f"{version}: FAILED ({' '.join(step)}): {done.stderr.strip().splitlines()[-1:]}"
    (folder / READY_MARKER).write_text("\n".join(REQUIREMENTS))
    return f"{version}: made in {folder} from {base}"


def main() -> int:
    lines = [prepare(version) for version in VERSIONS]
    for line in lines:
        print(f"python_versions: {line}")
    return 0  # a missing version makes its tests skip with the reason; it does not stop CI here


if __name__ == "__main__":
    sys.exit(main())
