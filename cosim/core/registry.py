"""The registry of component types: scene ``type`` name -> component class."""

from __future__ import annotations

from cosim.components.actuator import ActuatorChamber
from cosim.components.body import KirigamiBody
from cosim.components.chamber import Chamber
from cosim.components.environment import Stimuli
from cosim.components.feet import LumpedFeet
from cosim.components.gait import PlanarGait
from cosim.components.leak import Leak
from cosim.components.materials import LceMask, LceStrip, SwellingStrip, WovenStrip
from cosim.components.modules import ControlModule
from cosim.components.orifice import Orifice
from cosim.components.sources import Atmosphere, PressureSource, PrescribedPressure, Pump
from cosim.components.stroke import StrokeDrive
from cosim.components.valve import BistableValve
from cosim.fmi.importer.importer import FmuComponent

COMPONENTS = {cls.type_name: cls for cls in (
    Atmosphere, PressureSource, PrescribedPressure, Pump, Orifice, Leak, Chamber, ActuatorChamber,
    BistableValve, LumpedFeet, PlanarGait, KirigamiBody,
    Stimuli, LceStrip, LceMask, SwellingStrip, ControlModule, StrokeDrive, WovenStrip,
)}

#: types whose declarations come from a file (an FMU), not from physics written here: scenes use them
#: like components, the physics contract of tests/test_components.py does not apply to them
ADAPTERS = {cls.type_name: cls for cls in (FmuComponent,)}
