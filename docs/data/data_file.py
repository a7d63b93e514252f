"""What every docs/data script writes the same way: the header of its JSON and the file itself."""
from __future__ import annotations

import datetime
import json
import platform
from collections.abc import Iterable
from importlib.metadata import version
from pathlib import Path
from typing import Any


def header(what: str, packages: Iterable[str]) -> dict[str, Any]:
    """what the file holds, when it was written (UTC) and with which versions."""
    return {"what": what, "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "versions": {"python": platform.python_version(), **{name: version(name) for name in packages}}}


def write(path: Path, document: dict[str, Any]) -> int:
    """Write the JSON atomically, say so; the script's exit code."""
    from fascdf.files import atomic_write

    atomic_write(path, json.dumps(document, indent=2) + "\n")
    print(f"wrote {path}")
    return 0
