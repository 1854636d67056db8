"""The on-disk store of finished cases: one JSON record per case hash in ``OUT.cases/``, written
atomically, so an interrupted sweep run again recomputes only the missing cases."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from cosim.core.version import __version__
from cosim.io import files as files_io
from cosim.io.files import TEMP_SUFFIX, discard, write_and_publish

__all__ = ["STATUS", "Store", "store_dir", "series_dir", "remove_stale", "publish_file", "complete"]

STATUS = ("ok", "failed", "refused", "lost")      # lost: the worker died or the task failed (not stored)


def store_dir(output: str | os.PathLike) -> Path:
    """Where the per-case records of the sweep written to ``output`` live (``OUT.cases/``)."""
    output = Path(output)
    return output.with_name(output.stem + ".cases")


def series_dir(output: str | os.PathLike) -> Path:
    """Where the per-case time series live (``OUT.series/``, with ``index.json``)."""
    output = Path(output)
    return output.with_name(output.stem + ".series")


def remove_stale(folder: Path) -> None:
    """Temporary files of processes that no longer run (killed mid-write), once per sweep."""
    for tmp in folder.glob(f".*{TEMP_SUFFIX}"):
        parts = tmp.name[1:].split(".")      # HASH.json.PID.cosim-tmp or HASH.nc.PID.RANDOM.cosim-tmp
        pid = parts[2] if len(parts) >= 4 else ""
        if pid.isdigit() and not files_io._alive(int(pid)):
            tmp.unlink(missing_ok=True)


class Store:
    """One JSON record per finished case, named by its hash, written atomically."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)

    def path(self, h: str) -> Path:
        return self.folder / f"{h}.json"

    def get(self, h: str) -> dict | None:
        try:
            rec = json.loads(self.path(h).read_text())
        except (OSError, ValueError):
            return None
        return rec if isinstance(rec, dict) and rec.get("hash") == h else None

    def put(self, rec: dict) -> None:
        publish_file(self.path(rec["hash"]), json.dumps(rec, sort_keys=True, default=_json_default).encode())


def publish_file(path: Path, data: bytes | None = None, write=None) -> None:
    """Atomic write of one small file of a folder holding thousands: a temporary file beside it
    (``.<name>.<pid>.cosim-tmp``, cosim.io.files' pattern, so stale ones are recognised), then a rename.
    Bytes go through four system calls (created with the umask's permissions, no chmod, no scan of
    the folder); ``write(tmp)`` is for files written by a library (cosim.io.files.temporary_path)."""
    if write is not None:
        write_and_publish(write, path)
        return
    tmp = path.with_name(f".{path.name}.{os.getpid()}{TEMP_SUFFIX}")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0), 0o666)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        discard(tmp)
        raise


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return str(value)


def complete(rec: dict | None, sw, series: Path | None) -> bool:
    """A stored record serves this sweep: finished, same version, every metric asked for, the series."""
    if rec is None or rec.get("cosim") != __version__ or rec.get("status") not in ("ok", "failed", "refused"):
        return False
    if rec["status"] != "ok":
        return True
    if not set(sw.columns) <= set(rec.get("metrics", {})):
        return False
    return series is None or bool(rec.get("series")) and (series / rec["series"]).is_file()
