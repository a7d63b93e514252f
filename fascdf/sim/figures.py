"""Saving matplotlib figures: atomically, in the format the file name gives."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from fascdf.files import atomic_writer


def save_figure(fig: Any, target: Path, dpi: float | None = None) -> Path:
    """Write `fig` to `target` (format from the suffix) through a temporary file, and close it."""
    import matplotlib.pyplot as plt

    try:
        with atomic_writer(target) as handle:
            fig.savefig(handle, format=Path(target).suffix.lstrip(".") or "png", dpi=dpi)
    finally:
        plt.close(fig)
    return Path(target)
