"""Atomic file writing: nothing a user computed is lost to a half-written file.

Every file is first written under a recognisable temporary name beside its target,
``.<name>.<random>.cosim-tmp``, and renamed onto the target only when it is complete.
"""

from __future__ import annotations

import glob
import os
import re
import tempfile
from pathlib import Path
from typing import Callable

from cosim.core.errors import CosimError

__all__ = ["TEMP_SUFFIX", "atomic_write", "temporary_path", "publish", "discard", "check_target",
           "same_file", "safe_name"]

TEMP_SUFFIX = ".cosim-tmp"


class OutputError(CosimError):
    """An output target that cannot or must not be written."""


def check_target(path: str | os.PathLike, what: str = "output") -> Path:
    """Refuse, before anything is computed, a target that is not (or cannot become) a regular file
    in a writable folder: a directory, a device, a FIFO or a socket is never replaced. Removes
    temporary files of the same target left by processes that no longer run."""
    path = Path(path)
    if path.exists() or path.is_symlink():
        if not path.is_file():
            raise OutputError(f"cannot write the {what} to {path}: it exists and is not a regular file "
                              f"(expected a file name)")
    directory = path.parent if str(path.parent) else Path(".")
    try:
        directory.mkdir(parents=True, exist_ok=True)
        discard(temporary_path(path))
    except OSError as exc:
        raise OutputError(f"cannot write the {what} to {path}: {exc.strerror or exc}") from None
    _remove_stale(path)
    return path


def safe_name(name: str, default: str = "cosim") -> str:
    """A file name made from a scene's name: letters, digits, '-', '_' and inner dots only (no
    separators, NUL or leading dot), at most 100 characters; ``default`` if nothing is left."""
    text = re.sub(r"[^A-Za-z0-9._-]+", "_", str(name)).lstrip("._")[:100].rstrip(".")
    return text or default


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """True if two paths name the same file (existing or not)."""
    a, b = Path(a), Path(b)
    if a.exists() and b.exists():
        return os.path.samefile(a, b)
    return a.resolve() == b.resolve()


def _remove_stale(path: Path) -> None:
    directory = path.parent if str(path.parent) else Path(".")
    for tmp in directory.glob(f".{glob.escape(path.name)}.*{TEMP_SUFFIX}"):
        pid = tmp.name[len(path.name) + 2:].split(".", 1)[0]
        if pid.isdigit() and not _alive(int(pid)):
            tmp.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:   # exists, owned by someone else
        return True
    return True


def temporary_path(path: str | os.PathLike) -> Path:
    """Create (empty, exclusively) and return a temporary file beside ``path``:
    ``<folder>/.<name>.<pid>.<random>.cosim-tmp``. The folder is created if missing."""
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    directory.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=directory, prefix=f".{path.name}.{os.getpid()}.", suffix=TEMP_SUFFIX)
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
    path = check_target(path)
    write_and_publish(write, path)
    return path


def write_and_publish(write: Callable[[Path], None], path: Path) -> None:
    """``write(tmp)`` on a temporary file beside ``path``, then the rename onto it; the temporary file
    is removed on any failure. No checks of the target (:func:`atomic_write` makes them)."""
    tmp = temporary_path(path)
    try:
        write(tmp)
        publish(tmp, path)
    except BaseException:
        discard(tmp)
        raise
