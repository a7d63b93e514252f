"""Reproducible FMU archives: sorted entries, fixed timestamps and permissions."""
from __future__ import annotations

import io
import zipfile
from collections.abc import Callable
from pathlib import Path

from fascdf.files import atomic_write

FIXED_ZIP_TIME = (2020, 1, 1, 0, 0, 0)


def zip_bytes(entries: dict[str, bytes]) -> bytes:
    """A ZIP archive of entries: sorted names, fixed timestamps and permissions."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=FIXED_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # Unix, whatever the building host
            info.external_attr = 0o644 << 16
            archive.writestr(info, entries[name])
    return buffer.getvalue()


def archive_entries(path: Path, exclude: Callable[[str], bool] | None = None) -> dict[str, bytes]:
    """The files of a ZIP archive (folders left out), minus those `exclude` names."""
    with zipfile.ZipFile(path) as original:
        return {info.filename: original.read(info) for info in original.infolist()
                if not info.is_dir() and not (exclude and exclude(info.filename))}


def normalise_archive(path: Path, exclude: Callable[[str], bool] | None = None) -> None:
    """Rewrite an FMU with sorted entries and fixed timestamps (reproducible bytes), leaving
    out the entries `exclude` names."""
    atomic_write(path, zip_bytes(archive_entries(path, exclude)))
