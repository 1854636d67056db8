"""The validation table: every number of the supplement the model can produce, side by side with it.

Runs each comparison with He et al. 2023 ([SM]; docs/facts.md) that the model can make today and writes
``docs/validation.md`` (or --out DIR/validation.md): one row per comparison, paper number | figure or
text | model | tolerance or scatter | predicted or calibrated (and from what) | holds, and its dataset
``validation.nc`` (one entry per row along ``row``: the model's number, the acceptance band
[low, high], whether it holds, and the texts). The table is generated: every verdict is the model's
number against the band, so a rerun after a model change updates it (``holds`` is never written by
hand). A row the model cannot produce (a run that fails) is kept with a NaN and "no".

Kinds: *predicted* (the number comes out of parameters that were not chosen to produce it),
*calibrated* (a parameter was set so that this number comes out: then the row only checks the
calibration still holds), *estimate* (the paper gives no number; docs/facts.md's estimate is the band).

    python experiments/validation.py [--quick] [--out DIR]

``--quick`` (the tests' mode, under 3 minutes): shorter valve and crawl runs and coarser lattice paths;
the same rows.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
import tomllib
import warnings
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

import cosim
import kirigami_steering as ks
import kirigami_tensile as kt
import lce_kinetics as lk
import strip_length as sl
import truth_tables as tt
from cosim.analysis.oscillation import cycle_metrics
from cosim.components.body import BodyGeometry, KirigamiBodyParams
from cosim.components.environment import GAIN_BOUNDS, beam_gain
from cosim.components.materials import LCE_MATERIALS, STEFAN_BOLTZMANN, end_conduction, stiffness_scale
from cosim.io.files import atomic_write
from cosim.io.scene import bundled, load, loads
from cosim.robot import truth_table
from cosim.robot.prepare import curve_of
from crawl_straight import crawl_metrics
from ramp_scenes import ramp_scene

INF = math.inf


@dataclass(frozen=True)
class Row:
    key: str          # a stable name (the tests check every key is in the table)
    paper: str        # the paper's number or statement
    where: str        # figure or text of [SM]
    model: float      # the model's number (NaN: not produced)
    unit: str
    low: float        # acceptance band [low, high] in ``unit``
    high: float
    tolerance: str    # where the band comes from
    kind: str         # predicted | calibrated | estimate
    basis: str        # from what

    @property
    def holds(self) -> bool:
        return bool(np.isfinite(self.model) and self.low <= self.model <= self.high)


def _row(key, paper, where, model, unit, band, tolerance, kind, basis) -> Row:
    return Row(key, paper, where, float(model), unit, float(band[0]), float(band[1]), tolerance, kind, basis)


# -- the comparisons ---------------------------------------------------------------------------------

def valve_rows(quick: bool) -> list[Row]:
    out = []
    for fidelity in ("switch", "membrane"):
        res = cosim.run(load(bundled("oscillator"), {
            "experiment": {"duration": 15.0 if quick else 30.0, "output_interval": "1 ms"},
            "components": {"valve": {"params": {"fidelity": fidelity}}}}))
        m = cycle_metrics(res, "valve", "actuator.gauge_pressure")
        imposed = "calibrated" if fidelity == "switch" else "predicted"
        out.append(_row(f"valve_trough_{fidelity}", "12 kPa trough", "[SM] 'Operational principle'", m.trough / 1e3,
                        "kPa", (11.5, 12.5), "printed to 1 kPa", imposed,
                        "switch valve: its reset pressure is set to 12 kPa" if fidelity == "switch" else
                        "membrane valve: snap-through of the membrane model, reset set to 12 kPa"))
        if fidelity == "switch":
            out.append(_row("valve_period", "not reported (Est. 2-6 s)", "docs/facts.md Gaps 5", m.period, "s",
                            (2.0, 6.0), "Gaps 5 estimate", "estimate", "pump 1.5 mL/s (Est.), 10 mL actuator"))
            out.append(_row("valve_peak", "not reported (Est. 20-25 kPa)", "docs/facts.md Gaps 4", m.peak / 1e3,
                            "kPa", (20.0, 25.0), "Gaps 4 estimate", "calibrated", "snap pressure set to 22 kPa"))
    return out


def actuator_rows(quick: bool) -> list[Row]:
    res = cosim.run(loads(ramp_scene("actuator_extension", rtol=1e-8, interval="50 ms", body='fidelity = "table"')))
    eps = float(np.interp(12e3, res["actuator.gauge_pressure"], res["actuator.extension"]))
    return [_row("elongation_12kPa", "below 10 % at 12 kPa", "[SM] 'Operational principle'", 100 * eps, "%",
                 (0.0, 10.0), "a bound", "predicted", "HGO wall law of [SM] Fig. S6A; tube size Est. (Gaps 3)")]


def crawl_rows(quick: bool) -> list[Row]:
    out = []
    # (forward, backward, lateral = the coupled law's isotropic part mu_0, the least it accepts)
    for mu, kind, basis in (((0.1, 0.8, 0.0821), "calibrated", "feet friction 0.1 / 0.8 chosen (docs/performance.md §1)"),
                            ((0.3, 1.0, 0.2821), "predicted", "feet friction 0.3 / 1.0 of docs/facts.md Gaps 6 (Est.)")):
        cycles = 8 if quick else 20
        res = cosim.run(load(bundled("crawler"), {
            "experiment": {"duration": 1.6 * (cycles + 1), "output_interval": "10 ms"},
            "components": {"gait": {"params": {"forward_friction": mu[0], "backward_friction": mu[1],
                                               "lateral_friction": mu[2]}}}}))
        m = crawl_metrics(res, cycle_metrics(res, "valve", "actuator.gauge_pressure").period)
        out.append(_row(f"crawl_per_cycle_mu_{mu[0]:g}_{mu[1]:g}", "about 1 cm per cycle", "[SM] Fig. S2",
                        m["cm_per_cycle"], "cm", (0.7, 1.3), "'approximately': +-30 % (Est.)", kind, basis))
    return out


def critical_strain(hinge_thickness: float) -> float:
    """The rotation-to-stretch transition of the body's force-strain curve: where the tangent of the
    rotation branch (at eps = 0) meets the tangent of the stretch branch (at the table's last point,
    45 %)."""
    geometry = BodyGeometry.of(dataclasses.replace(KirigamiBodyParams(), hinge_thickness=hinge_thickness))
    curve = curve_of(geometry.curve_key())
    e, f = np.asarray(curve.extension), np.asarray(curve.force)
    s = np.gradient(f, e)
    return float((f[-1] - s[-1] * e[-1] - f[0]) / (s[0] - s[-1]))


def body_rows(quick: bool) -> list[Row]:
    thin, thick = critical_strain(1.0e-3), critical_strain(1.7e-3)
    basis = "rigid squares with hinge springs, hinge 1.0 x 1.0 mm, squares 10 mm (Est.); tangent intersection"
    return [_row("critical_strain_1.0mm", "27 % (1.0 mm hinge)", "[SM] Fig. S10A", 100 * thin, "%", (24.5, 29.5),
                 "+-2.5 points (reading the curve)", "predicted", basis),
            _row("critical_strain_1.7mm", "12.5 % (1.7 mm hinge)", "[SM] Fig. S10A", 100 * thick, "%", (10.0, 15.0),
                 "+-2.5 points (reading the curve)", "predicted", basis.replace("1.0 x", "1.7 x"))]


def lattice_rows(quick: bool) -> list[Row]:
    force = 0.02

    def alpha(k1, k2):
        f, a, _ = ks.steering_path(k1, k2, 0.1, 0.05, math.radians(60.0))
        rising = f[: int(np.argmax(f)) + 1]
        return math.degrees(abs(np.interp(force, rising, a[: len(rising)])))

    k1 = [alpha(v, 0.02) for v in (0.1, 0.2, 0.5)]
    k2 = [alpha(0.2, v) for v in (0.01, 0.05)]
    f_lo, e_lo = kt.tensile_curve(0.2, 0.01, 0.1)
    f_hi, e_hi = kt.tensile_curve(0.2, 0.05, 0.1)
    stretch = float(np.interp(0.05, f_lo, e_lo) / np.interp(0.05, f_hi, e_hi))
    basis = "the project's lattice (its corner pattern mirrors the printed Eqs. 1-6: components/kirigami.py)"
    return [_row("steering_K1_spread", "K1 matters little", "[SM] Fig. S5 (K1 0.1-0.5, K2 0.02, lambda 0.1)",
                 100 * (max(k1) - min(k1)) / np.mean(k1), "%", (0.0, 10.0),
                 f"'little': under 10 % (Est.) of |alpha| at F = {force:g} K_l a", "predicted", basis),
            _row("steering_K2_rise", "steering rises steeply as K2 falls", "[SM] Fig. S5 (K2 0.01 vs 0.05)",
                 k2[0] / k2[1], "ratio", (2.0, INF), "'steeply': more than 2x (Est.)", "predicted", basis),
            _row("tensile_K2_rise", "extension rises steeply as K2 falls", "[SM] Fig. S4C (K2 0.01 vs 0.05)",
                 stretch, "ratio", (2.0, INF), "'steeply': more than 2x at F = 0.05 K_l a (Est.)", "predicted",
                 basis)]


def strip_rows(quick: bool) -> list[Row]:
    res = cosim.run(load(bundled("lce_kinetics")))
    rows = {d: lk.kinetics(res, d) for d in lk.DISTANCES_MM}
    basis = ("lamp 600 W, radiant 0.85, beam half-angle 30 deg (gain 11.6); natural convection, radiation, "
             "conduction; T_NI 80 degC, width 16 K")
    out = [_row("fig_s18_steady_320mm", "strain steady about 100 s after light on", "[SM] Fig. S18A",
                rows[320].steady_95, "s", (75.0, 125.0), "+-25 s at 320 mm (Est. reading)", "calibrated",
                basis + " (beam and width calibrated here)"),
           _row("fig_s18_zero_2pc", "back to zero within 160 s after light off", "[SM] Fig. S18A",
                max(k.zero_2 for k in rows.values()), "s", (0.0, 160.0), "below 2 % of the plateau, all distances",
                "predicted", basis),
           _row("fig_s18_zero_1pc", "back to zero within 160 s after light off", "[SM] Fig. S18A",
                max(k.zero_1 for k in rows.values()), "s", (0.0, 160.0), "below 1 % of the plateau, all distances",
                "predicted", basis),
           _row("fig_s18_plateau_320mm", "30-40 % actuation strain (Est.)", "docs/facts.md Gaps 8",
                100 * rows[320].plateau, "%", (30.0, 40.0), "Gaps 8 estimate", "estimate", "eps_max 0.35 (Est.)")]
    m = LCE_MATERIALS["cnt_lce"]
    ratio = stiffness_scale(m.hot_temperature, m.hot_force / m.cold_force, m.hot_temperature, 353.15, 16.0, 297.15)
    out.append(_row("fig_s19_force_ratio", "50 N -> 10 N from 24 to 145 degC", "[SM] Fig. S19A", m.cold_force * ratio,
                    "N", (9.5, 10.5), "printed to 1 N", "calibrated", "the stiffness ratio is set from it"))
    return out


def strip_force_rows(quick: bool) -> list[Row]:
    force = {}
    for length, temp in ((35.0, 24.0), (45.0, 24.0), (45.0, 145.0), (55.0, 145.0)):
        force[(length, temp)] = sl.run_case(length, temp)[1]
    t = sl.THRESHOLD
    basis = "strip E 3 MPa (Est.), eps_max 0.35, rods 3 pitches apart (Gaps 2); 'constrains': >= 1.8 N"
    return [_row("fig_s21_35mm_cold", "35 mm constrains at 24 degC", "[SM] Fig. S21", force[(35.0, 24.0)], "N",
                 (t, INF), "Fig. S23C's 1.8 N as the threshold", "predicted", basis),
            _row("fig_s21_45mm_cold", "45 mm does not constrain at 24 degC", "[SM] Fig. S21", force[(45.0, 24.0)], "N",
                 (0.0, t), "Fig. S23C's 1.8 N as the threshold", "predicted", basis),
            _row("fig_s21_45mm_hot", "45 mm constrains at 145 degC", "[SM] Fig. S21", force[(45.0, 145.0)], "N",
                 (t, INF), "Fig. S23C's 1.8 N as the threshold", "predicted", basis),
            _row("fig_s21_55mm_hot", "55 mm does not constrain at 145 degC", "[SM] Fig. S21", force[(55.0, 145.0)],
                 "N", (0.0, t), "Fig. S23C's 1.8 N as the threshold", "predicted", basis),
            _row("fig_s23c_force", "1.8 N at 25 % strain, 24 degC (module)", "[SM] Fig. S23C", force[(45.0, 24.0)],
                 "N", (1.44, 2.16), "+-20 % (Est. reading)", "predicted",
                 "the 45 mm strip alone (the module's pinned layers are not modelled); used as a threshold")]


def logic_rows(quick: bool) -> list[Row]:
    gates = ("OR", "NAND") if quick else tuple(tt.GATES)
    rows = [r for gate in gates for r in tt.run_gate(gate)]
    differ = sum(not r.matches for r in rows)
    out = [_row("truth_tables_stroke", "every row of OR, NOR, AND, NAND, XOR", "[SM] Figs. S31-S39", differ,
                f"of {len(rows)} rows differ", (0, 0), f"none may differ ({', '.join(gates)})", "calibrated",
                "the prescribed-stroke robot on point feet; +-5 deg threshold and the lamps' row (Est.) chosen on it")]
    # NAND with both inputs on the pneumatic robot of `make run` (table body, body-wide feet)
    head, rest = bundled("phototaxis").read_text().split("[components.world]", 1)
    head = head.replace('duration = "210 s"', f'duration = "{tt.DURATION:g} s"')
    text = head + tt._world() + "\n" + tt.GATES["NAND"][0] + "\n" + rest[rest.index("[[connections]]"):]
    given = tomllib.loads(text)["components"]["world"]["params"]
    overrides = truth_table.overrides_for({"A": 1, "B": 1, "C": 0}, tt.STIMULI, "world", tt.DURATION, given)
    res = cosim.run(loads(text, overrides))
    psi = np.asarray(res["gait.mean_heading"])
    turn = math.degrees(psi[-1] - np.interp(tt.SETTLE, res.time, psi))
    out.append(_row("nand_both_pneumatic", "NAND A = B = 1: straight", "[SM] Figs. S37-S38", turn, "deg",
                    (-5.0, 5.0), "the +-5 deg 'straight' band", "predicted",
                    "the pneumatic robot of `make run` (table body, body-wide feet), the stroke robot's modules"))
    return out


def phototaxis_rows(quick: bool) -> list[Row]:
    res = cosim.run(load(bundled("phototaxis")))
    t, psi = res.time, np.degrees(res["gait.mean_heading"])
    at = float(np.interp(90.0, t, psi))
    basis = "the pneumatic robot with module 3; lamps 600 W, 15 deg beams (gain 42), places Est."
    strips = [v.name for v in res.variables if v.name.endswith("_strip.temperature")]
    peak = max(float(res[name].max()) for name in strips) - 273.15
    return [_row("phototaxis_left", "turns toward the lamp on its left", "[SM] Fig. S25, Movie S5", at - psi[0],
                 "deg", (5.0, INF), "a turn beyond 5 deg", "predicted", basis),
            _row("phototaxis_right", "then toward the lamp on its right", "[SM] Fig. S25, Movie S5", psi[-1] - at,
                 "deg", (-INF, -5.0), "a turn beyond 5 deg", "predicted", basis),
            _row("phototaxis_strip_peak", "no damage in the runs (implied)", "[SM] Figs. S24-S25",
                 peak, "degC", (-INF, 250.0), "below the degradation estimate (Gaps 12)", "predicted", basis)]


def lamp_rows(quick: bool) -> list[Row]:
    gain = beam_gain(math.radians(30.0))
    # the least gain that brings a CNT-LCE film at 420 mm to T_NI (Fig. S18A: it actuates there), from the
    # steady balance of the default losses (natural convection, conduction, radiation)
    from scipy.optimize import brentq   # deferred: heavy
    t_a, t_ni, d = 297.15, 353.15, 0.42
    dt = t_ni - t_a
    loss = (2 * 1.42 * (math.sqrt(dt * dt + 1) / 0.015) ** 0.25 + end_conduction(0.2, 1e-3, 0.045)) * dt \
        + 2 * 0.9 * STEFAN_BOLTZMANN * (t_ni ** 4 - t_a ** 4)
    m_of = brentq(lambda m: 0.9 * 0.85 * 600 * (m + 1) / (2 * math.pi) / (d * d + 0.05 ** 2 * (m + 1) / 2) - loss,
                  0.0, 500.0)
    out = [_row("lamp_gain", "600 W lamp, irradiance not given", "[SM] Figs. S18, S24", gain, "x isotropic",
                GAIN_BOUNDS, "a reflector lamp: Lambertian 4 to 15 deg spot 42 (Gaps 12)", "calibrated",
                "beam half-angle 30 deg calibrated to Fig. S18A"),
           _row("lamp_gain_needed", "the film actuates at 420 mm", "[SM] Fig. S18A", 2 * (m_of + 1), "x isotropic",
                GAIN_BOUNDS, "the least gain bringing the film to T_NI at 420 mm", "predicted",
                "heat balance with the default losses, T_NI 80 degC")]
    bench = loads(f"""
[environment]
temperature = "24 degC"
[experiment]
duration = 600
output_interval = 1.0
[components.world]
type = "stimuli"
params = {{ lamp_power = ["600 W"], lamp_x = [0.0], lamp_y = ["200 mm"], site_x = [0.0], site_y = [0.0], site_normal = ["90 deg"] }}
[components.film]
type = "lce_strip"
[[connections]]
from = "world.irradiance_0"
to = "film.irradiance"
""")
    with warnings.catch_warnings():   # it passes its rated temperature: this row reports it
        warnings.simplefilter("ignore", RuntimeWarning)
        res = cosim.run(bench)
    out.append(_row("overheating_200mm", "200 mm 'to prevent overheating from occurring too rapidly'",
                    "[SM] Fig. S31", float(res["film.temperature"][-1]) - 273.15, "degC", (-INF, 250.0),
                    "steady below the degradation estimate (Gaps 12)", "predicted",
                    "the Fig. S18 lamp (30 deg beam) at 200 mm, default losses"))
    return out


SECTIONS = (valve_rows, actuator_rows, crawl_rows, body_rows, lattice_rows, strip_rows, strip_force_rows,
            lamp_rows, phototaxis_rows, logic_rows)
#: every row's key, in table order (the tests check that the table has each)
KEYS = ("valve_trough_switch", "valve_period", "valve_peak", "valve_trough_membrane", "elongation_12kPa",
        "crawl_per_cycle_mu_0.1_0.8", "crawl_per_cycle_mu_0.3_1", "critical_strain_1.0mm", "critical_strain_1.7mm",
        "steering_K1_spread", "steering_K2_rise", "tensile_K2_rise", "fig_s18_steady_320mm", "fig_s18_zero_2pc",
        "fig_s18_zero_1pc", "fig_s18_plateau_320mm", "fig_s19_force_ratio", "fig_s21_35mm_cold", "fig_s21_45mm_cold",
        "fig_s21_45mm_hot", "fig_s21_55mm_hot", "fig_s23c_force", "lamp_gain", "lamp_gain_needed",
        "overheating_200mm", "phototaxis_left", "phototaxis_right", "phototaxis_strip_peak", "truth_tables_stroke",
        "nand_both_pneumatic")


#: what is known about a row that does not hold (shown only while it does not)
WHY = {
    "valve_trough_membrane": "the membrane valve closes below the 12 kPa that the switch valve imposes",
    "crawl_per_cycle_mu_0.1_0.8": "set by feet friction that was chosen, not measured (issue 18 item 3)",
    "crawl_per_cycle_mu_0.3_1": "docs/facts.md Gaps 6's suggested 0.3 / 1.0 (not measured) with this actuator (item 3)",
    "critical_strain_1.0mm": "rigid squares with hinge springs stiffen near 35 % whatever the hinge (item 2)",
    "critical_strain_1.7mm": "rigid squares with hinge springs stiffen near 35 % whatever the hinge (item 2)",
    "steering_K1_spread": "the lattice's corner pattern mirrors the printed equations (item 1)",
    "fig_s18_zero_1pc": "natural convection weakens near the room's temperature: the last per cent cools slowly",
    "fig_s23c_force": "the module's own pinned layers are not modelled; the strip alone is slack when cold",
    "nand_both_pneumatic": "the modules do not cancel the lock on the pneumatic robot's body-wide feet (item 5)",
    "truth_tables_stroke": "a truth-table row changed class (lamp or heat model)",
    "phototaxis_strip_peak": "the phototaxis spots heat the strips past the degradation estimate",
    "overheating_200mm": "the Fig. S18 lamp at 200 mm heats a film past the degradation estimate",
}


# -- the table -------------------------------------------------------------------------------------

def _number(v: float) -> str:
    if not np.isfinite(v):
        return "–" if np.isinf(v) else "NaN"
    return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.0f}"


def _band(r: Row) -> str:
    if np.isinf(r.low) and np.isinf(r.high):
        return "any"
    if np.isinf(r.high):
        return f"≥ {_number(r.low)}"
    if np.isinf(r.low):
        return f"≤ {_number(r.high)}"
    return f"{_number(r.low)}–{_number(r.high)}"


def markdown(rows: list[Row], seconds: float, quick: bool) -> str:
    held = sum(r.holds for r in rows)
    lines = ["# Validation against the supplement", "",
             f"Generated by `python experiments/validation.py{' --quick' if quick else ''}` "
             f"({seconds:.0f} s): do not edit by hand; rerun it after a model change. {held} of {len(rows)} rows hold.",
             "Kinds: *predicted* (not set to produce this number), *calibrated* (a parameter was set from it: the "
             "row checks the calibration still holds), *estimate* (no number in the paper: docs/facts.md's "
             "estimate is the band). Sources of the estimates: docs/facts.md (Gaps N).", "",
             "| paper number | figure or text | model | tolerance or scatter | predicted or calibrated (from what) | holds |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.paper} | {r.where} | {_number(r.model)} {r.unit} | {_band(r)} {r.unit}: {r.tolerance} | "
                     f"{r.kind}: {r.basis} | {'yes' if r.holds else '**no**'} |")
    failing = [r for r in rows if not r.holds]
    lines += ["", "Rows that do not hold, and why (issue 18):", ""]
    lines += [f"- {r.paper} ({r.where}): {WHY.get(r.key, 'not explained yet')}" for r in failing] or ["- none"]
    lines.append("")
    return "\n".join(lines)


def dataset(rows: list[Row]):
    import xarray as xr   # deferred: heavy
    data = {f.name: ("row", [getattr(r, f.name) for r in rows]) for f in fields(Row) if f.name != "key"}
    data["holds"] = ("row", np.array([r.holds for r in rows], dtype=np.int8), {"meaning": "1: low <= model <= high"})
    return xr.Dataset(data, coords={"row": [r.key for r in rows]},
                      attrs={"source": "experiments/validation.py", "paper": "He et al., Sci. Adv. 9, eade9247 (2023)"})


def run(quick: bool) -> list[Row]:
    rows = []
    for section in SECTIONS:
        t0 = time.perf_counter()
        try:
            got = section(quick)
        except Exception as exc:   # a comparison that cannot run still has its rows: NaN, "no"
            print(f"{section.__name__}: failed ({type(exc).__name__}: {exc})")
            got = []
        rows += got
        print(f"{section.__name__}: {len(got)} rows in {time.perf_counter() - t0:.1f} s")
    have = {r.key for r in rows}
    for key in KEYS:
        if key not in have:
            rows.append(_row(key, "(not produced)", "", math.nan, "", (-INF, INF), "", "predicted",
                             "the comparison failed to run"))
    order = {k: i for i, k in enumerate(KEYS)}
    return sorted(rows, key=lambda r: order.get(r.key, len(order)))


def main(argv=None) -> list[Row]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs, the same rows (the tests' mode)")
    ap.add_argument("--out", default=None, help="output folder (default: docs/ of the repository)")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else Path(__file__).resolve().parents[1] / "docs"
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = run(args.quick)
    text = markdown(rows, time.perf_counter() - t0, args.quick)
    md = atomic_write(out / "validation.md", lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    nc = out / "validation.nc"
    dataset(rows).to_netcdf(nc)
    print(text)
    print(f"wrote {md} and {nc}")
    return rows


if __name__ == "__main__":
    main()
