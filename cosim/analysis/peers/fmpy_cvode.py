"""FMPy's CVode on the scene exported as a Model Exchange FMU (``cosim export-fmu``).

The FMU carries the same generated C residual; as Model Exchange it offers the ODE of its continuous
states (its algebraic variables solved inside the FMU) and the valve's snaps as event indicators, which
FMPy's CVode locates. The FMU is made by the caller (the export lives in a layer above this one) and
extracted once; the wall is one ``simulate_fmu`` call (instantiation included). FMPy reports neither
steps nor the event times, so those cells stay empty.
"""

from __future__ import annotations

import time

import numpy as np

from cosim.analysis.peers.common import PeerRun, output_grid


def available() -> bool:
    try:
        import fmpy  # noqa: F401  (deferred: fmpy is heavy and optional)
    except ImportError:
        return False
    return True


def run(unzipped: str, names: list[str], duration: float, interval: float, rtol: float) -> PeerRun:
    """Simulate the extracted FMU folder ``unzipped`` with CVode at ``rtol``, recording ``names``."""
    from fmpy import simulate_fmu   # deferred: fmpy is heavy and optional
    t0 = time.perf_counter()
    try:
        out = simulate_fmu(unzipped, fmi_type="ModelExchange", solver="CVode", relative_tolerance=rtol,
                           stop_time=duration, output_interval=interval, output=list(names))
    except Exception as exc:       # noqa: BLE001  (FMPy raises bare Exceptions for solver failures)
        return PeerRun("fmpy CVode", rtol, failure=str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__)
    wall = time.perf_counter() - t0
    grid = output_grid(duration, interval)
    t = np.asarray(out["time"], dtype=float)
    # FMPy adds a row at each event; the output grid's rows are the ones compared
    idx = np.searchsorted(t, grid - 1e-9 * max(interval, 1.0))
    idx = np.clip(idx, 0, len(t) - 1)
    keep = np.abs(t[idx] - grid) <= 1e-9 * max(duration, 1.0)
    values = {n: np.asarray(out[n], dtype=float)[idx[keep]] for n in names}
    return PeerRun("fmpy CVode", rtol, wall, -1, grid[keep], values)
