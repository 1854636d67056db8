"""Physical light and heat (components/environment.py, components/materials.py) against closed forms
solved independently: a strip's steady temperature from its heat balance (scipy's brentq on the
quartic), its heating time constant against the linearised m c / (h A + g A + 4 eps sigma A n T^3), and
the rated-temperature flag firing exactly where the temperature crosses the rated value (and not
otherwise).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.optimize import brentq

import cosim
from cosim.components.materials import STEFAN_BOLTZMANN

from test_materials import T_ROOM, bench, end_conduction_closed_form

RHO_C_T = 1100.0 * 1500.0 * 1e-3        # J/(m^2 K): the default film's heat capacity per area
ETA, EPS = 0.9, 0.9                     # CNT-LCE absorptance, emissivity (components/materials.py)


def _lamp(distance_mm=320, off=None):
    off = f', lamp_off = ["{off} s"]' if off else ""
    return (f'lamp_power = ["600 W"], lamp_x = [0.0], lamp_y = ["{distance_mm} mm"]{off}, site_x = [0.0], '
            f'site_y = [0.0], site_normal = ["90 deg"]')


def _run(film, world, duration, dt=1.0, rtol=1e-8):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = cosim.run(bench(film, world=world, duration=duration, dt=dt, rtol=rtol))
    return r, [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]


@pytest.mark.parametrize("h", [10.0, 25.0, 60.0])
def test_steady_temperature_is_the_root_of_the_quartic_heat_balance(h):
    # fixed convection h with radiation from both faces: eta E = (h + g)(T - T_a) + 2 eps sigma (T^4 - T_a^4)
    r, _ = _run(f'material = "cnt_lce", heat_transfer = {h}', _lamp(320), duration=1500.0, dt=5.0)
    e, g = float(r["world.irradiance_0"][0]), end_conduction_closed_form()

    def net(t):
        return ETA * e - (h + g) * (t - T_ROOM) - 2 * EPS * STEFAN_BOLTZMANN * (t ** 4 - T_ROOM ** 4)

    steady = brentq(net, T_ROOM, 2000.0, xtol=1e-12)
    assert r["film.temperature"][-1] == pytest.approx(steady, rel=1e-6)
    # settled: the last minute moved by less than the tolerance of the comparison
    assert abs(r["film.temperature"][-1] - r["film.temperature"][-13]) < 1e-4


def test_natural_convection_steady_state_is_its_own_balance_and_bounds_a_near_lamp():
    # the default law (natural convection 2 C (dT/H)^(1/4) + g + radiation) at 200 mm, solved by brentq
    r, _ = _run('material = "cnt_lce"', _lamp(200), duration=1500.0, dt=5.0)
    e, g = float(r["world.irradiance_0"][0]), end_conduction_closed_form()

    def net(t):
        dt = t - T_ROOM
        h = 2 * 1.42 * (math.sqrt(dt * dt + 1.0) / 0.015) ** 0.25
        return ETA * e - (h + g) * dt - 2 * EPS * STEFAN_BOLTZMANN * (t ** 4 - T_ROOM ** 4)

    steady = brentq(net, T_ROOM, 2000.0, xtol=1e-12)
    assert r["film.temperature"][-1] == pytest.approx(steady, rel=1e-6)
    # radiation is what limits it: without it (the same convection and conduction) it would run far hotter
    hot = brentq(lambda t: ETA * e - (2 * 1.42 * ((t - T_ROOM) / 0.015) ** 0.25 + g) * (t - T_ROOM), T_ROOM + 1,
                 5000.0)
    assert hot - T_ROOM > 1.5 * (steady - T_ROOM)


def test_small_step_heats_with_the_linearised_time_constant():
    # a dim lamp (25 m away: E ~ 7 W/m^2, a 0.1 K rise): T - T_a = dT (1 - exp(-t/tau)) with
    # tau = rho c t / (h + g + 4 eps sigma 2 T_a^3), the balance linearised about the room
    h = 20.0
    r, _ = _run(f'material = "cnt_lce", heat_transfer = {h}',
                'lamp_power = ["600 W"], lamp_x = [0.0], lamp_y = ["25 m"], site_x = [0.0], site_y = [0.0], '
                'site_normal = ["90 deg"]', duration=400.0, dt=0.5)
    e, g = float(r["world.irradiance_0"][0]), end_conduction_closed_form()
    k = h + g + 4 * EPS * STEFAN_BOLTZMANN * 2 * T_ROOM ** 3
    tau, rise = RHO_C_T / k, ETA * e / k
    truth = T_ROOM + rise * (1.0 - np.exp(-r.time / tau))
    # the neglected quadratic term is 6 eps sigma 2 T^2 dT^2 ~ 1e-3 of the linear one at dT ~ 0.1 K
    np.testing.assert_allclose(r["film.temperature"] - T_ROOM, truth - T_ROOM, rtol=2e-3, atol=1e-6)
    # the e-folding time read off the run (interpolated) is tau
    frac = (r["film.temperature"] - T_ROOM) / (r["film.temperature"][-1] - T_ROOM)
    t63 = float(np.interp(1.0 - math.exp(-1.0), frac, r.time))
    assert t63 == pytest.approx(tau * (1.0 + 1e-3), rel=3e-3)


def test_the_rated_flag_fires_exactly_where_the_temperature_crosses_it():
    # the linear law (closed form): T = T_a + dT (1 - exp(-t/tau)); rated at 60 degC, degradation at 100 degC
    g = end_conduction_closed_form()
    film = (f'material = "cnt_lce", radiation = false, heat_transfer = {40.0 - g!r}, '
            f'rated_temperature = "60 degC", degradation_temperature = "100 degC"')
    r, warned = _run(film, _lamp(320, off=120), duration=300.0)
    e = float(r["world.irradiance_0"][0])
    tau, rise = RHO_C_T / 40.0, ETA * e / 40.0
    names = list(r.event_name)
    assert names.count("over_rated") == 1 and names.count("degrading") == 1
    for name, limit in (("over_rated", 333.15), ("degrading", 373.15)):
        t_event = float(r.event_time[names.index(name)])
        # the closed form's crossing time, and the recorded temperature there
        assert t_event == pytest.approx(-tau * math.log(1.0 - (limit - T_ROOM) / rise), rel=1e-6)
        assert float(np.interp(t_event, r.time, r["film.temperature"])) == pytest.approx(limit, rel=1e-5)
    # cooling back below the limits is not an event (upward crossings only); the run warns once per limit
    assert names.count("over_rated") == 1
    assert len(warned) == 2 and all("component 'film'" in w for w in warned)
    assert "rated temperature" in warned[0] and "60 degC" in warned[0]
    assert "degradation temperature" in warned[1] and "100 degC" in warned[1]


def test_a_film_below_its_ratings_is_not_flagged():
    # the default ratings (150 / 250 degC) at 420 mm (about 80 degC): no event, no warning
    r, warned = _run('material = "cnt_lce"', _lamp(420, off=120), duration=200.0)
    assert r["film.temperature"].max() < 423.15
    assert "over_rated" not in list(r.event_name) and not warned
    # rated just below the run's peak: flagged (the limit itself decides, nothing else)
    peak = float(r["film.temperature"].max())
    r2, warned2 = _run(f'material = "cnt_lce", rated_temperature = {peak - 0.5}', _lamp(420, off=120),
                       duration=200.0)
    assert list(r2.event_name).count("over_rated") == 1 and len(warned2) == 1


def test_ratings_out_of_order_are_refused_before_solving():
    from cosim.core.errors import SceneError
    with pytest.raises(SceneError) as info:
        bench('rated_temperature = "200 degC", degradation_temperature = "150 degC"')
    assert "components.film.params.degradation_temperature" in str(info.value)
    assert "below the rated" in str(info.value)
