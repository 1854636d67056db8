"""Parameters that default to the scene's environment (the ``[environment]`` table).

A component lists in ``environment_defaults`` the parameter fields whose default ``None``
means "the environment's value" (field -> :class:`cosim.core.component.Environment` field). They
are resolved when the component is built: ``component.params`` holds the numbers (the
environment's where the scene gave none), so every such parameter is an ordinary runtime slot
of its own (``s.p.<name>``, label ``component.name``): giving or binding a value later changes
the parameter vector only, never the equations. ``component.given_params`` keeps the values as
given (None = from the environment) and ``component.environment_fields`` names the fields that
took the environment's value, so that a new environment can be re-applied by rebuilding the
component from ``given_params`` with it.

``ambient_params`` are those fields that *describe* the environment itself (an ambient
pressure, the atmosphere's state): the scene loader warns when a scene gives one a value that
disagrees with the ``[environment]`` table. Other environment-defaulted fields (a chamber's
initial temperature, a supply's air temperature) may legitimately differ from it.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar, Mapping


class UsesEnvironment:
    """Mixin for :class:`cosim.core.component.Component` subclasses (see the module docstring)."""

    environment_defaults: ClassVar[Mapping[str, str]] = {}
    ambient_params: ClassVar[tuple[str, ...]] = ()

    def __init__(self, name, params=None, environment=None):
        super().__init__(name, params, environment)
        self.given_params = self.params
        taken = {field: float(getattr(self.environment, env_field))
                 for field, env_field in self.environment_defaults.items()
                 if getattr(self.params, field) is None}
        self.environment_fields = frozenset(taken)
        if taken:
            self.params = dataclasses.replace(self.params, **taken)
