"""The cycle-averaged robot (cosim.robot.averaged) against the full model, its cache and its fallbacks."""

from __future__ import annotations

import math

import numpy as np
import pytest

import cosim
from cosim.cli import main
from cosim.core.errors import SceneError
from cosim.robot import averaged

N = 12


@pytest.fixture(scope="module")
def crawler():
    """The averaged crawler over N cycles and the full model to its last row (1 ms output)."""
    ds = averaged.run(cosim.load_scene("crawler"), N)
    t_end = float(ds["time"][-1]) + 0.01
    full = cosim.run("crawler", set={"experiment.duration": f"{t_end} s", "experiment.output_interval": "1 ms"},
                     record=["gait.x", "gait.y", "gait.heading"])
    return ds, full


def _snaps(full):
    return np.array([e.time for e in full.events if e.component == "valve" and e.name == "snap_open"])


def test_crawler_distance_is_n_times_the_full_models_cycle(crawler):
    ds, full = crawler
    snaps = _snaps(full)
    # the averaged rows sit lead_time before the full model's snaps (the same cycles): each cycle, a
    # restart, carries the event time's error at rtol 1e-6 (measured 2.5e-6 of a period): 5 rtol per cycle
    k = np.arange(len(ds["time"]))
    gap = np.abs(ds["time"].values + ds.attrs["lead_time"] - snaps[:len(k)])
    assert np.all(gap <= 5e-6 * 1.31 * k + 1e-9)
    x_at = np.interp(snaps, full.time, full["gait.x"])
    advance = x_at[-1] - x_at[-2]               # one cycle on the limit cycle, the full model
    dist = float(ds["x"][-1] - ds["x"][1])       # cycle 1 on: the start from rest is row 0's
    # rtol 1e-6 on ~6.5 mm per cycle (plus the 1 ms grid's interpolation): 1e-4 relative
    assert dist == pytest.approx((N - 1) * advance, rel=1e-4)
    assert float(ds["x"][-1] - ds["x"][0]) == pytest.approx(x_at[N] - x_at[0], rel=1e-2)
    assert np.all(ds["heading"].values == 0.0) and np.all(np.abs(ds["y"].values) < 1e-12)
    assert ds.attrs["n_reused"] >= N - 3      # one steady cycle computed, the rest reused


def test_crawler_period_matches_full_model(crawler):
    ds, full = crawler
    snaps = _snaps(full)
    # 5 rtol, as above
    assert np.diff(ds["time"].values)[-1] == pytest.approx(np.diff(snaps)[N - 1], rel=5e-6)
    assert float(ds["period"][-1]) == pytest.approx(np.diff(snaps)[N - 1], rel=5e-6)


SWITCH = 12.0
LAMP = {"components.world.params.lamp_on": [f"{SWITCH} s", "1000 s"],
        "components.world.params.lamp_off": ["1000 s", "1001 s"],
        "components.world.params.lamp_x": ["0.3 m", "0.75 m"]}


@pytest.fixture(scope="module")
def switched():
    """Phototaxis with its first lamp switched on at 12 s (dark before: the strips at ambient)."""
    sc = cosim.load_scene("phototaxis", set=LAMP)
    return averaged.run(sc, 14)


def test_lamp_switch_forces_the_full_model(switched):
    ds = switched
    t, src = ds["time"].values, ds["source"].values
    names = ds["source"].attrs["flag_meanings"].split()
    before = src[1:][t[1:] < SWITCH]
    assert (before == names.index("reused")).sum() >= 3          # dark and steady: the cache is reused
    k = int(np.flatnonzero(t > SWITCH)[0])                       # the cycle that holds the switch
    assert names[src[k]] == "fallback"
    assert names[src[k + 1]] == "fallback"                      # the irradiance jumped from 0 over it
    temp = ds["eyes_left_strip.temperature"].values
    assert np.ptp(temp[t < SWITCH]) < 1e-6 and temp[-1] > temp[k] + 1.0


def test_lamp_switch_against_full_model(switched):
    ds = switched
    t = ds["time"].values
    full = cosim.run("phototaxis", set={**LAMP, "experiment.duration": f"{t[-1] + 0.02} s",
                                        "experiment.output_interval": "2 ms"},
                     record=["gait.x", "gait.y", "gait.heading", "eyes_left_strip.temperature"])
    x, y, h = (np.interp(t, full.time, full[f"gait.{v}"]) for v in ("x", "y", "heading"))
    crawled = float(np.sum(np.hypot(np.diff(x), np.diff(y))))
    assert np.max(np.hypot(ds["x"].values - x, ds["y"].values - y)) < 1e-3 * crawled
    assert np.max(np.abs(ds["heading"].values - h)) < math.radians(0.01)
    temp = np.interp(t, full.time, full["eyes_left_strip.temperature"])
    assert np.max(np.abs(ds["eyes_left_strip.temperature"].values - temp)) < 0.1


def test_stroke_cycles_are_the_drive_period():
    ds = averaged.run(cosim.load_scene("phototaxis_stroke"), 2)
    assert np.allclose(ds["period"].values, 3.0, rtol=0, atol=1e-12)
    assert np.allclose(ds["time"].values, [3.0, 6.0, 9.0], rtol=0, atol=1e-9)


@pytest.mark.parametrize("kwargs, key", [
    ({"model": "avg"}, "model"), ({"model": "averaged", "cycles": 0}, "cycles"),
    ({"model": "averaged", "cycles": 2.5}, "cycles"), ({"model": "averaged", "cycles": True}, "cycles"),
    ({"model": "averaged", "cycles": "10"}, "cycles"), ({"cycles": 3}, "cycles"),
    ({"model": "averaged", "record": ["gait.x"]}, "record"), ({"model": "averaged", "max_wall": 1.0}, "max_wall"),
])
def test_bad_input_is_refused_with_its_key(kwargs, key):
    with pytest.raises(SceneError) as err:
        cosim.run("crawler", **kwargs)
    assert err.value.problems[0][0] == key


@pytest.mark.parametrize("value, key", [({"stat": 1e-3}, "tolerances.stat"), ({"jump": -1}, "tolerances.jump"),
                                        ({"period": float("nan")}, "tolerances.period"), (3, "tolerances")])
def test_bad_tolerances(value, key):
    with pytest.raises(SceneError) as err:
        averaged.run(cosim.load_scene("crawler"), 2, tolerances=value)
    assert err.value.problems[0][0] == key


def test_scene_without_a_gait_is_refused():
    with pytest.raises(SceneError, match="planar_gait"):
        averaged.run(cosim.load_scene("oscillator"), 2)
    with pytest.raises(SceneError, match="expected a loaded Scene"):
        averaged.run("crawler", 2)


def test_cli(tmp_path, capsys):
    assert main(["run", "crawler", "--model", "bogus", "-o", str(tmp_path / "a.nc")]) == 2
    assert "model: 'bogus'" in capsys.readouterr().err
    assert main(["run", "crawler", "--model", "averaged", "--cycles", "0", "-o", str(tmp_path / "a.nc")]) == 2
    assert "cycles: 0" in capsys.readouterr().err
    assert not (tmp_path / "a.nc").exists()
    assert main(["run", "crawler", "--model", "averaged", "--cycles", "3", "-o", str(tmp_path / "a.nc")]) == 0
    import xarray as xr   # deferred: heavy
    with xr.open_dataset(tmp_path / "a.nc") as ds:
        assert ds.sizes["cycle"] == 4 and ds.attrs["model"] == "averaged"
        assert set(ds["source"].attrs["flag_meanings"].split()) == {"computed", "reused", "fallback"}
