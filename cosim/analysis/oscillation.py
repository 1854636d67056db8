"""Measures of a solved oscillation: period, trough, peak, rise and fall times.

Works on a :class:`cosim.io.results.RunResult`, or on a results file through
:class:`cosim.io.results.StoredResult`, which reads only the columns measured (a long streamed run
is never loaded whole). Cycles are
delimited by the valve's logged ``snap_open`` / ``snap_close`` events, which both valve
fidelities record (the switch at its mode changes, the membrane when its position passes
through the midpoint).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from cosim.components.valve import BistableValve
from cosim.io.results import StoredResult


@dataclass(frozen=True)
class CycleMetrics:
    cycles: int
    period: float          # s, mean time between openings (first opening excluded from none)
    period_spread: float   # s, max - min of the individual periods
    rise_time: float       # s, mean closed (filling) time per cycle
    fall_time: float       # s, mean open (venting) time per cycle
    peak: float            # Pa gauge, mean maximum pressure per cycle
    trough: float          # Pa gauge, mean minimum pressure per cycle
    first_opening: float   # s

    def table(self) -> str:
        return "\n".join([
            f"  cycles            {self.cycles}",
            f"  period            {self.period:.5f} s  (spread {self.period_spread:.2e} s)",
            f"  rise (filling)    {self.rise_time:.5f} s",
            f"  fall (venting)    {self.fall_time:.5f} s",
            f"  peak              {self.peak / 1e3:.3f} kPa gauge",
            f"  trough            {self.trough / 1e3:.3f} kPa gauge",
            f"  first opening     {self.first_opening:.5f} s",
        ])


def summaries(components, result) -> list[tuple[str, str]]:
    """What ``cosim run`` prints about a finished run, as (component name, line): each component's own
    lines (``Component.summary``: the gait's distance, ...) and a bistable valve's cycles. ``result``
    is a RunResult, a StoredResult or the path of a results file."""
    result = _as_result(result)
    return [(c.name, line) for c in components for line in (*c.summary(result), *cycle_summary(result, c))]


def _as_result(result):
    """A path of a results file read as a StoredResult; anything else as it is."""
    return StoredResult(result) if isinstance(result, (str, os.PathLike)) else result


def cycle_summary(result, component) -> list[str]:
    """The command line's lines about ``component`` if it is a bistable valve that cycled: period, rise
    and fall times, range of the sensed pressure ([] for any other component, or no complete cycle)."""
    if not isinstance(component, BistableValve):
        return []
    try:
        m = cycle_metrics(result, component.name, f"{component.name}.sensed_pressure")
    except (ValueError, KeyError):
        return []
    return [f"{m.cycles} cycles, period {m.period:.4f} s (rise {m.rise_time:.4f} s, fall {m.fall_time:.4f} s), "
            f"sensed pressure {m.trough / 1e3:.2f} to {m.peak / 1e3:.2f} kPa gauge"]


def cycle_metrics(result, valve: str, pressure: str | None = None) -> CycleMetrics:
    """Metrics over the complete cycles (opening to opening) after the first opening of the
    component named ``valve``; peak and trough are those of the variable ``pressure`` (a gauge
    pressure; default: the valve's own ``sensed_pressure``). ``result``: a RunResult, a StoredResult or
    the path of a results file; its time must not decrease (as every run's does)."""
    result = _as_result(result)
    if pressure is None:
        pressure = f"{valve}.sensed_pressure"
    comp = np.array(result.event_component)
    names = np.array(result.event_name)
    t_ev = np.asarray(result.event_time)
    opens = t_ev[(comp == valve) & (names == "snap_open")]
    closes = t_ev[(comp == valve) & (names == "snap_close")]
    if len(opens) < 2:
        raise ValueError(f"fewer than two openings of {valve!r}: no complete cycle to measure")
    periods = np.diff(opens)
    closes_after = np.array([closes[closes > t][0] if np.any(closes > t) else np.nan for t in opens])
    fall = closes_after - opens
    rise = opens[1:] - closes_after[:-1]
    t = np.asarray(result.time)
    p = result[pressure]
    peaks, troughs = [], []
    # the rows with a <= t <= b of each cycle, found by bisection (time is sorted): the same rows as
    # a mask over the whole run, without a pass over it per cycle
    for lo, hi in zip(np.searchsorted(t, opens[:-1], "left"), np.searchsorted(t, opens[1:], "right")):
        if hi > lo:
            peaks.append(p[lo:hi].max())
            troughs.append(p[lo:hi].min())
    return CycleMetrics(cycles=len(periods), period=float(periods.mean()),
                        period_spread=float(periods.max() - periods.min()),
                        rise_time=float(np.nanmean(rise)), fall_time=float(np.nanmean(fall[:-1] if len(fall) > 1 else fall)),
                        peak=float(np.mean(peaks)), trough=float(np.mean(troughs)), first_opening=float(opens[0]))
