"""The registry of component types: scene ``type`` name -> component class."""

from __future__ import annotations

from components.actuator import ActuatorChamber
from components.body import KirigamiBody
from components.chamber import Chamber
from components.environment import Stimuli
from components.feet import LumpedFeet
from components.gait import PlanarGait
from components.leak import Leak
from components.materials import LceMask, LceStrip, SwellingStrip, WovenStrip
from components.modules import ControlModule
from components.orifice import Orifice
from components.sources import Atmosphere, PressureSource, PrescribedPressure, Pump
from components.stroke import StrokeDrive
from components.valve import BistableValve
from cosim.fmu.importer import FmuComponent

COMPONENTS = {cls.type_name: cls for cls in (
    Atmosphere, PressureSource, PrescribedPressure, Pump, Orifice, Leak, Chamber, ActuatorChamber,
    BistableValve, LumpedFeet, PlanarGait, KirigamiBody,
    Stimuli, LceStrip, LceMask, SwellingStrip, ControlModule, StrokeDrive, WovenStrip,
)}

#: types whose declarations come from a file (an FMU), not from physics written here: scenes use them
#: like components, the physics contract of tests/test_components.py does not apply to them
ADAPTERS = {cls.type_name: cls for cls in (FmuComponent,)}
