"""The registry: the one place that names a scene's plug-ins, by module path, loaded on first use.

* **component types** -- a scene's ``type = "..."`` -> its class. The physics lives in
  :mod:`cosim.components`; the FMU adapter in :mod:`cosim.fmi.importer`.
* **adapters** -- types whose declarations come from a file (an FMU), not from physics written in
  cosim: scenes use them like components; the physics contract of the component tests does not apply.
* **preparers** -- component type -> ``prepare(component)``, run by the assembly before the
  component's equations are built: what an application computes for a component and hands it as data
  (the robot's lattice statics for the kirigami body and the control modules, :mod:`cosim.robot.prepare`).
* **scene sections** -- a top-level table of a scene handled by a plug-in that rewrites the scene's
  data before its components are read: ``expand(problems, data) -> data``. The robot application's
  ``[modules.NAME]`` shorthand is one (:mod:`cosim.robot.builder`).

The kernel imports none of them: an entry is a ``"module:attribute"`` string until something asks for
it, so the framework never imports the application, and a run loads only the components its scene
names. A user's own component or section registers with :func:`register_component` /
:func:`register_section` (a class or function, or a ``"module:attribute"`` string).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, MutableMapping


class LazyRegistry(MutableMapping):
    """A name -> object mapping whose values are ``"module:attribute"`` strings until first read."""

    def __init__(self, entries: dict[str, str]):
        self._entries: dict[str, object] = dict(entries)

    def __getitem__(self, name: str):
        value = self._entries[name]
        if isinstance(value, str):
            module, _, attr = value.partition(":")
            value = self._entries[name] = getattr(importlib.import_module(module), attr)
        return value

    def __setitem__(self, name: str, value) -> None:
        self._entries[name] = value

    def __delitem__(self, name: str) -> None:
        del self._entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, name) -> bool:
        return isinstance(name, str) and name in self._entries   # a scene's type may be any TOML value


_PHYSICS = "cosim.components"

#: scene ``type`` -> component class (each class's ``type_name`` is its key: tests check it)
COMPONENTS = LazyRegistry({
    "atmosphere": f"{_PHYSICS}.sources:Atmosphere",
    "pressure_source": f"{_PHYSICS}.sources:PressureSource",
    "prescribed_pressure": f"{_PHYSICS}.sources:PrescribedPressure",
    "pump": f"{_PHYSICS}.sources:Pump",
    "orifice": f"{_PHYSICS}.orifice:Orifice",
    "leak": f"{_PHYSICS}.leak:Leak",
    "chamber": f"{_PHYSICS}.chamber:Chamber",
    "actuator_chamber": f"{_PHYSICS}.actuator:ActuatorChamber",
    "bistable_valve": f"{_PHYSICS}.valve:BistableValve",
    "lumped_feet": f"{_PHYSICS}.feet:LumpedFeet",
    "planar_gait": f"{_PHYSICS}.gait:PlanarGait",
    "kirigami_body": f"{_PHYSICS}.body:KirigamiBody",
    "stimuli": f"{_PHYSICS}.environment:Stimuli",
    "lce_strip": f"{_PHYSICS}.materials:LceStrip",
    "lce_mask": f"{_PHYSICS}.materials:LceMask",
    "swelling_strip": f"{_PHYSICS}.materials:SwellingStrip",
    "control_module": f"{_PHYSICS}.modules:ControlModule",
    "stroke_drive": f"{_PHYSICS}.stroke:StrokeDrive",
    "woven_strip": f"{_PHYSICS}.materials:WovenStrip",
})

#: types whose declarations come from a file (an FMU), not from physics written here
ADAPTERS = LazyRegistry({"fmu": "cosim.fmi.importer.component:FmuComponent"})

#: top-level scene tables handled by a plug-in: name -> ``expand(problems, data) -> data``
SECTIONS = LazyRegistry({"modules": "cosim.robot.builder:expand"})


def register_component(cls_or_path, type_name: str | None = None) -> None:
    """Make a component class usable as ``type = "<type_name>"`` in scenes (default: its ``type_name``)."""
    if isinstance(cls_or_path, str):
        if type_name is None:
            raise ValueError("register_component: a 'module:Class' string needs its type_name")
        COMPONENTS[type_name] = cls_or_path
    else:
        COMPONENTS[type_name or cls_or_path.type_name] = cls_or_path


def register_section(name: str, expand: Callable | str) -> None:
    """Handle a top-level scene table ``[name]`` with ``expand(problems, data) -> data``."""
    SECTIONS[name] = expand


#: component type -> ``prepare(component)``: hands a component what the application computes for it
#: before its equations are built (the kirigami body's statics: cosim.robot.prepare)
PREPARERS = LazyRegistry({"kirigami_body": "cosim.robot.prepare:prepare_body",
                   "control_module": "cosim.robot.prepare:prepare_module"})


def register_preparer(type_name: str, prepare: Callable | str) -> None:
    """Prepare every component of ``type_name`` with ``prepare(component)`` before it is assembled."""
    PREPARERS[type_name] = prepare


def prepare(component):
    """``component`` handed what its type's preparer computes (if it has one and is not prepared yet)."""
    if component.type_name in PREPARERS and not getattr(component, "prepared", False):
        PREPARERS[component.type_name](component)
    return component
