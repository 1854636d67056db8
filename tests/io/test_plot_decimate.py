"""Decimation of the plotted lines (cosim.io.plot.decimate, Columns): every time interval keeps its
first and last sample and its extremes, so a decimated figure has the full one's envelope and axis
limits; read in chunks it keeps a superset of the same extremes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cosim.io import plot
from cosim.io.plot import Columns, PlotError, build_figure, decimate

from test_plot import _run

values = arrays(np.float64, st.integers(1, 400),
                elements=st.one_of(st.floats(-1e6, 1e6), st.just(float("nan")), st.sampled_from([0.0, 1.0])))


def _buckets(t, buckets):
    """The interval of each sample, by its definition: ``buckets`` equal intervals of [t0, t1]."""
    span = t[-1] - t[0]
    if span <= 0:
        return np.zeros(t.size, dtype=int)
    return np.clip(np.floor((t - t[0]) * (buckets / span)).astype(int), 0, buckets - 1)


@settings(max_examples=300, deadline=None)
@given(y=values, buckets=st.integers(1, 50), irregular=st.booleans())
def test_each_interval_keeps_its_ends_and_its_extremes(y, buckets, irregular):
    rng = np.random.default_rng(y.size)
    t = np.cumsum(rng.uniform(0.1, 2.0, y.size)) if irregular else np.arange(y.size, dtype=float)
    kept = decimate(t, y, buckets)
    assert np.all(np.diff(kept) > 0) and kept.size <= 5 * buckets
    ids = _buckets(t, buckets)
    for b in np.unique(ids):
        inside = np.flatnonzero(ids == b)
        mine = np.intersect1d(kept, inside)
        assert inside[0] in mine and inside[-1] in mine
        finite = inside[np.isfinite(y[inside])]
        if finite.size:
            assert np.nanmin(y[mine]) == y[finite].min() and np.nanmax(y[mine]) == y[finite].max()
        if finite.size < inside.size:
            assert np.isnan(y[mine]).any()          # a gap in the line stays a gap


@settings(max_examples=100, deadline=None)
@given(y=arrays(np.float64, st.integers(30, 300), elements=st.floats(-1e3, 1e3)), buckets=st.integers(1, 7),
       chunk=st.integers(1, 40))
def test_reading_in_chunks_keeps_the_same_extremes(y, buckets, chunk):
    ds = _run(nt=y.size)
    ds = ds.assign({"valve.mdot": ("time", y, ds["valve.mdot"].attrs)})
    whole = Columns(ds, buckets).line("valve.mdot")
    old = plot._CHUNK_ROWS
    plot._CHUNK_ROWS = chunk
    try:
        chunked = Columns(ds, buckets).line("valve.mdot")
    finally:
        plot._CHUNK_ROWS = old
    t = np.asarray(ds["time"].values)
    if y.size <= 4 * buckets:                       # as many points as pixels: every sample
        assert np.array_equal(whole[1], y)
        return
    assert set(whole[0]) <= set(chunked[0])          # a chunk boundary splits an interval: more, never fewer
    ids = _buckets(t, buckets)
    for tt, yy in (whole, chunked):
        got = _buckets(tt, buckets) if tt.size else tt
        for b in np.unique(ids):
            assert yy[got == b].max() == y[ids == b].max() and yy[got == b].min() == y[ids == b].min()


def test_the_rising_steps_are_found_across_chunks(monkeypatch):
    ds = _run(nt=1001)
    t, valve = np.asarray(ds["time"].values), np.asarray(ds["valve.mode"].values)
    expected = t[np.flatnonzero(np.diff(valve) > 0) + 1]
    for chunk in (1, 7, 100, 1 << 17):
        monkeypatch.setattr(plot, "_CHUNK_ROWS", chunk)
        assert np.array_equal(Columns(ds).rises("valve.mode"), expected)


def _limits(fig):
    return [(ax.get_xlim(), ax.get_ylim()) for ax in fig.axes]


@pytest.mark.parametrize("robot", [False, True])
def test_a_decimated_figure_has_the_full_ones_axis_limits(robot):
    ds = _run(nt=20_001, robot=robot)                # 2 000 samples a cycle, ten cycles
    full, reduced = build_figure(ds, buckets=None), build_figure(ds, buckets=60)
    assert len(full.axes) == len(reduced.axes)
    for (fx, fy), (rx, ry) in zip(_limits(full), _limits(reduced)):
        assert fx == pytest.approx(rx, rel=1e-12) and fy == pytest.approx(ry, rel=1e-12)
    drawn = [line for ax in reduced.axes for line in ax.lines]
    assert max(len(line.get_xdata()) for line in drawn) <= 5 * 60 + 10   # a point or so per pixel, not 20 001
    assert max(len(line.get_xdata()) for ax in full.axes for line in ax.lines) == 20_001


def test_the_zoom_reads_only_its_window():
    ds = _run(nt=20_001, robot=True)
    fig = build_figure(ds, buckets=60)
    zoom = fig.axes[1]
    x = zoom.lines[0].get_xdata()
    lo, hi = (float(v) for v in zoom.get_title(loc="left").split("(")[1].split(" s")[0].split(" to "))
    assert x.min() >= lo - 1e-9 and x.max() <= hi + 1e-3 and len(x) <= 5 * 60


def test_a_bad_bucket_count_is_refused():
    for bad in (0, -3, 2.5, "10"):
        with pytest.raises(PlotError, match="buckets"):
            decimate(np.arange(5.0), np.arange(5.0), bad)
        with pytest.raises(PlotError, match="buckets"):
            build_figure(_run(), buckets=bad)
