"""Atomic file writing: nothing a user computed is lost to a half-written file.

Every file is first written under a recognisable temporary name beside its target,
``.<name>.<random>.cosim-tmp``, and renamed onto the target only when it is complete.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable

__all__ = ["TEMP_SUFFIX", "atomic_write", "temporary_path", "publish", "discard"]

TEMP_SUFFIX = ".cosim-tmp"


def temporary_path(path: str | os.PathLike) -> Path:
    """Create (empty, exclusively) and return a temporary file beside ``path``:
    ``<folder>/.<name>.<random>.cosim-tmp``. The folder is created if missing."""
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    directory.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=directory, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    os.close(fd)
    return Path(tmp_name)


def _umask() -> int:
    try:  # Linux: read it without changing it (os.umask is process-wide and racy)
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    umask = os.umask(0)
    os.umask(umask)
    return umask


def publish(tmp: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Give the finished temporary file ordinary permissions (mkstemp creates 0600) and
    rename it atomically onto ``path`` (replacing an existing file)."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)
    return Path(path)


def discard(tmp: str | os.PathLike) -> None:
    """Remove a temporary file if it is there."""
    Path(tmp).unlink(missing_ok=True)


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it onto ``path``.

    On any failure the temporary file is removed and an existing ``path`` is left untouched.
    """
    path = Path(path)
    tmp = temporary_path(path)
    try:
        write(tmp)
        publish(tmp, path)
    except BaseException:
        discard(tmp)
        raise
    return path
