"""The kirigami body's force-extension curve and bending, tabulated from the lattice's statics.

F_bar(eps) (in units of K_l a) and alpha(eps) [rad] under prescribed extension
(:meth:`cosim.robot.statics.LatticeStatics.stretch_path`) on a uniform grid of extensions, for one
normalised lattice (N_w, N_L, theta0, K1, K2, constraints). Computing a table takes about half a
second, so tables are cached on disk under ``$COSIM_CACHE_DIR`` (the native build cache's folder,
:func:`cosim.solver.native.backend.cache_dir`) in ``body_tables/``, keyed by a SHA-256 of the lattice's
parameters and this module's table version, written atomically (:func:`cosim.io.files.atomic_write`).
A cache entry that cannot be read, or whose stored key differs, is recomputed.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.components.body import ROBOT_LATTICE
from cosim.components.kirigami import Constraint, Lattice, critical_strain, normalised_stiffness
from cosim.core.errors import WallTimeExceeded
from cosim.io.files import atomic_write
from cosim.robot.statics import LatticeStatics
from cosim.solver.native.backend import cache_dir

TABLE_VERSION = 2     # 2: the printed corner pattern and the ligament hinge law by default


@dataclass(frozen=True)
class BodyTable:
    extension: np.ndarray     # eps grid, from 0
    force: np.ndarray         # F / (K_l a)
    bending: np.ndarray       # alpha [rad], + left
    key: str


def table_key(params: dict) -> str:
    text = json.dumps({"version": TABLE_VERSION, **params}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def table_folder() -> Path:
    return cache_dir() / "body_tables"


def compute(params: dict) -> BodyTable:
    """The table of ``params`` (see :meth:`cosim.components.body.BodyGeometry.curve_key`), solved now.

    Raises WallTimeExceeded naming the table if the current wall-clock limit passes meanwhile."""
    lattice = Lattice(int(params["n_width"]), int(params["n_length"]), theta0=float(params["theta0"]), side=1.0,
                      constraints=tuple(Constraint(*c) for c in params["constraints"]),
                      **{**ROBOT_LATTICE, **{k: params[k] for k in ROBOT_LATTICE if k in params}})
    eps = np.linspace(0.0, float(params["max_extension"]), int(params["points"]))
    try:
        statics = LatticeStatics(lattice, (1.0, float(params["k1"]), float(params["k2"])))
        force, alpha, _ = statics.stretch_path(eps)
    except WallTimeExceeded as exc:
        raise WallTimeExceeded(f"computing the body's force-extension table ({lattice.n_width} x "
                               f"{lattice.n_length} squares, {len(eps)} extensions)", exc.elapsed, exc.limit) from None
    return BodyTable(eps, np.asarray(force), np.asarray(alpha), table_key(params))


_MEMORY: dict[str, BodyTable] = {}


def body_table(params: dict) -> BodyTable:
    """The cached table of ``params`` (memory, then disk, else computed and stored)."""
    key = table_key(params)
    if key in _MEMORY:
        return _MEMORY[key]
    path = table_folder() / f"{key}.npz"
    table = _read(path, key)
    if table is None:
        table = compute(params)
        _write(path, table, params)
    _MEMORY[key] = table
    return table


def _read(path: Path, key: str) -> BodyTable | None:
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["key"]) != key:
                return None
            table = BodyTable(np.array(data["extension"]), np.array(data["force"]), np.array(data["bending"]), key)
    except (OSError, KeyError, ValueError, EOFError):
        return None
    n = len(table.extension)
    if n < 2 or len(table.force) != n or len(table.bending) != n or not (
            np.all(np.isfinite(table.force)) and np.all(np.isfinite(table.bending))):
        return None
    return table


def _write(path: Path, table: BodyTable, params: dict) -> None:
    def write(tmp):
        with open(tmp, "wb") as fh:
            np.savez(fh, key=np.array(table.key), extension=table.extension, force=table.force,
                     bending=table.bending, params=np.array(json.dumps(params, sort_keys=True)))
    try:
        atomic_write(path, write)
    except OSError:
        pass   # an unwritable cache only costs the recomputation next time



def predicted_critical_strain(hinge_thickness, hinge_length, square_side, opening_angle, *, hinge_law="ligament",
                              n_width=4, n_length=14, max_extension=0.45, points=46) -> float:
    """The rotation-to-stretch critical strain ([SM] Fig. S10A) of a body's hinge geometry [m, rad]: the
    break point (:func:`cosim.components.kirigami.critical_strain`) of its force-extension curve from 0 to
    ``max_extension`` under prescribed extension, the body's loading (normalised lattice, K1 and K2 from
    the hinge, theta0 = pi/4 - opening/2)."""
    k1, k2 = normalised_stiffness(hinge_thickness, hinge_length, square_side)
    lattice = Lattice(n_width, n_length, theta0=0.25 * math.pi - 0.5 * opening_angle, hinge_law=hinge_law)
    eps = np.linspace(0.0, max_extension, points)
    force, _, _ = LatticeStatics(lattice, (1.0, k1, k2)).stretch_path(eps)
    return critical_strain(eps, force)
