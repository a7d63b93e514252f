"""Files written whole or not at all: the one atomic write of the project, and file digests.

Every result, FMU and table goes through `atomic_write` (or `atomic_writer` for a stream):
the data goes to a temporary file beside the target, which gets the permissions a plain
`open()` would give (0666 minus the umask; mkstemp alone makes it 0600) and is renamed over
the target only when complete. An interrupted write leaves the old file untouched.
`check_output_folder` / `check_output_file` check an output path before a command starts
(exit 2 with one line, never a traceback halfway).
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from fascdf.errors import UserError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_writer(path: Path, mode: str = "wb", private: bool = False) -> Iterator[IO]:
    """Open a temporary file beside `path` for writing; on success it replaces `path`.

    private: readable by its owner only (0600) from the first byte on, for secrets such as
    private keys; otherwise the permissions a plain open() would give."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_writer writes only ('w' or 'wb'), not {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as handle:
            yield handle
        if not private:  # mkstemp made it 0600
            os.chmod(temporary, 0o666 & ~_umask())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def atomic_write(path: Path, data: bytes | str, private: bool = False) -> Path:
    """Write `data` (bytes, or text as UTF-8) to `path` atomically and return the path."""
    with atomic_writer(path, "wb", private) as handle:
        handle.write(data.encode() if isinstance(data, str) else data)
    return Path(path)


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _nearest_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate
    return Path(".")


def check_output_folder(path: Path, option: str) -> Path:
    """A folder a command will create or write into; UserError (exit 2) naming the option
    when it is a file, lies under a file, or cannot be written."""
    path = Path(path).expanduser()
    if path.exists() and not path.is_dir():
        raise UserError(option, str(path), "is a file, not a folder", "give a folder path (it is created if missing)")
    existing = _nearest_existing(path.absolute())
    if not existing.is_dir():
        raise UserError(option, str(path), f"{existing} is a file, so no folder can be made under it",
                        "give a path whose parents are folders")
    try:  # a real probe: os.access says yes to root, and knows nothing of read-only mounts
        os.rmdir(tempfile.mkdtemp(prefix=".fascdf-probe-", dir=existing))
    except OSError as error:
        raise UserError(option, str(path), f"cannot write in {existing} ({error.strerror})",
                        "choose a folder you can write to") from None
    return path


def check_output_file(path: Path, option: str, suffixes: tuple[str, ...] = ()) -> Path:
    """A file a command will write (replacing it); UserError (exit 2) naming the option when
    it is a folder, its folder cannot be made or written, or its suffix is not one of `suffixes`."""
    path = Path(path).expanduser()
    if path.is_dir():
        raise UserError(option, str(path), "is a folder, not a file", "give a file path")
    if suffixes and path.suffix.lower() not in suffixes:
        raise UserError(option, str(path), f"must end in {' or '.join(suffixes)}", f"e.g. out{suffixes[0]}")
    check_output_folder(path.absolute().parent, option)
    return path
