"""The registry of component types: scene ``type`` name -> component class."""

from __future__ import annotations

from components.actuator import ActuatorChamber
from components.body import KirigamiBody
from components.chamber import Chamber
from components.environment import Stimuli
from components.feet import LumpedFeet
from components.gait import PlanarGait
from components.leak import Leak
from components.materials import LceMask, LceStrip, SwellingStrip
from components.orifice import Orifice
from components.sources import Atmosphere, PressureSource, PrescribedPressure, Pump
from components.valve import BistableValve
from cosim.fmu.importer import FmuComponent

COMPONENTS = {cls.type_name: cls for cls in (
    Atmosphere, PressureSource, PrescribedPressure, Pump, Orifice, Leak, Chamber, ActuatorChamber,
    BistableValve, FmuComponent, LumpedFeet, PlanarGait, KirigamiBody,
    Stimuli, LceStrip, LceMask, SwellingStrip,
)}
