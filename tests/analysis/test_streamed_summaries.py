"""What ``cosim run`` says about a run comes from its streamed file a column at a time
(:class:`cosim.io.results.StoredResult`) and is the same as from the run held in memory."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from cosim.analysis.oscillation import cycle_metrics, summaries
from cosim.io import scene as scene_io
from cosim.io.records import ComponentColumns, RunResult, VariableRecord
from cosim.io.results import StoredResult, from_dataset, read_dataset
from cosim.solver.simulate import diagnose, run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The bundled oscillator over 10 s, in memory and streamed to a file."""
    sc = scene_io.load(scene_io.bundled("oscillator_benchmark"), {"experiment": {"duration": "10 s"}})
    path = tmp_path_factory.mktemp("streamed") / "oscillator.nc"
    run(sc, output=path)
    return sc, run(sc), path


def test_stored_result_reads_what_read_dataset_reads(runs):
    _, _, path = runs
    stored, whole = StoredResult(path), from_dataset(read_dataset(path))
    assert stored.variable_names == whole.variable_names
    assert np.array_equal(stored.time, whole.time)
    for name in whole.variable_names:
        assert np.array_equal(stored[name], whole[name], equal_nan=True), name
        assert stored[name].dtype == whole[name].dtype, name
    assert np.array_equal(stored.event_time, whole.event_time)
    assert stored.event_component == whole.event_component and stored.event_name == whole.event_name
    with pytest.raises(KeyError, match="no variable"):
        stored["valve.nothing"]


def test_streamed_summaries_equal_the_in_memory_ones(runs):
    sc, memory, path = runs
    lines = summaries(sc.components, memory)
    assert any("cycles, period" in line for _, line in lines)
    assert summaries(sc.components, path) == lines
    assert summaries(sc.components, StoredResult(path)) == lines
    assert cycle_metrics(path, "valve") == cycle_metrics(memory, "valve")


def test_streamed_findings_equal_the_in_memory_ones(tmp_path):
    """A component's findings (here: a valve held open by an inlet that outflows its vent, a stall)
    read the same from the file as from memory."""
    sc = scene_io.load(scene_io.bundled("oscillator_benchmark"),
                       {"experiment": {"duration": "10 s"}, "components": {"supply": {"params": {
                           "gauge_pressure": "40 kPa"}}, "inlet": {"params": {"conductance": "1e-8 m^3/(s*Pa)"}}}})
    path = tmp_path / "stalled.nc"
    run(sc, output=path)   # a streamed run leaves its findings to the reader of the file
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        memory = run(sc)    # an in-memory one reports them itself
    found = []
    for result in (memory, StoredResult(path)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            diagnose(sc.components, result)
        found.append([str(w.message) for w in caught])
    assert any("valve" in line for line in found[0]) and found[0] == found[1]


def test_component_columns_read_only_what_is_asked():
    asked = []

    class Result:
        variable_names = ("valve.is_open", "valve.sensed_pressure", "feet.front_position")

        def __getitem__(self, name):
            asked.append(name)
            return np.zeros(3)

    values = ComponentColumns(Result(), "valve")
    assert sorted(values) == ["is_open", "sensed_pressure"] and len(values) == 2
    assert values.get("missing") is None and not asked
    values["is_open"]
    assert asked == ["valve.is_open"]


def test_cycle_windows_by_bisection_are_the_masked_ones():
    """Peaks and troughs per cycle from sorted time by bisection, as a mask over the whole run gives
    them (repeated times at events included)."""
    rng = np.random.default_rng(7)
    t = np.sort(np.concatenate([rng.uniform(0, 10, 400), np.repeat(rng.uniform(0, 10, 5), 2)]))
    p = rng.normal(size=t.size)
    opens = np.sort(rng.uniform(0.5, 9.5, 9))
    closes = opens + 0.05
    events = np.concatenate([opens, closes])
    order = np.argsort(events, kind="stable")
    names = np.array(["snap_open"] * opens.size + ["snap_close"] * closes.size)[order]
    result = RunResult(time=t, variables=(VariableRecord("v.sensed_pressure", "v", "Pa", "", "output", p),),
                       event_time=events[order], event_component=("v",) * events.size, event_name=tuple(names))
    m = cycle_metrics(result, "v")
    windows = [(t >= a) & (t <= b) for a, b in zip(opens[:-1], opens[1:])]
    assert m.peak == float(np.mean([p[w].max() for w in windows if w.any()]))
    assert m.trough == float(np.mean([p[w].min() for w in windows if w.any()]))
