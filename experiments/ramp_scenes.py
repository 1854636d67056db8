"""The scene text the body-mechanics experiments share, written once: a prescribed pressure ramping
into the force-balance actuator (the laboratory's controlled source, [SM] "Fluid control system"),
optionally stretching a kirigami body. experiments/actuator_extension.py, bending_vs_pressure.py and
strip_length.py (and tests/robot/test_modules.py through it) build on it.
"""

from __future__ import annotations

RAMP = 20.0      # s, 0 -> PEAK: slow enough to be quasi-static (the wall's relaxation is ~5 ms)
PEAK = 25e3      # Pa gauge, the buckling limit of docs/facts.md §2

#: the body's three connections to the actuator (components/body.py's interface)
BODY_WIRING = """[[connections]]
from = "actuator.extension"
to = "body.extension"
[[connections]]
from = "actuator.extension_rate"
to = "body.extension_rate"
[[connections]]
from = "body.force"
to = "actuator.load"
"""


def body_block(params: str) -> str:
    """A ``kirigami_body`` named body with the TOML inline-table contents ``params``, wired to the actuator."""
    return f'[components.body]\ntype = "kirigami_body"\nparams = {{ {params} }}\n' + BODY_WIRING


def ramp_scene(name: str, *, rtol: float, interval: str, body: str | None = None, peak: float = PEAK,
               duration: float = RAMP) -> str:
    """The ramp scene's TOML text (0 -> ``peak`` Pa gauge in ``duration`` s); ``body``: the body's params
    (None: the free actuator)."""
    text = f"""
[meta]
name = "{name}"
[solver]
rtol = {rtol!r}
[experiment]
duration = {duration}
output_interval = "{interval}"
[components.source]
type = "prescribed_pressure"
params = {{ times = [0, {duration}], gauge_pressures = [0, {peak}] }}
[components.inlet]
type = "orifice"
params = {{ conductance = "1e-9 m^3/(s*Pa)" }}
[components.actuator]
type = "actuator_chamber"
params = {{ rest_volume = "10 mL", rest_length = "14 cm", mechanics = "force_balance" }}
[[connections]]
from = "source.pressure"
to = "inlet.p_a"
[[connections]]
from = "actuator.pressure"
to = "inlet.p_b"
[[connections]]
from = "inlet.mass_flow"
to = "actuator.mass_flow_in"
"""
    return text if body is None else text + body_block(body)
