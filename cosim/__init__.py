"""cosim: lumped-parameter co-simulation of electronics-free soft robots (SUNDIALS IDA).

The Python API (:mod:`cosim.api`, docs/api.md)::

    import cosim
    result = cosim.run("phototaxis", set={"experiment.duration": "20 s"})
    result.dataset, result.events, result.stats
    result.plot("phototaxis.png")
    result.save("phototaxis.nc")
    cosim.scenes(), cosim.component_types(), cosim.load_scene("oscillator", set={"solver.rtol": 1e-8})
    best = cosim.design("oscillator_period").best      # optimise scene values (cosim.design)

(The component types are ``cosim.component_types()``: ``cosim.components`` is the package of the physics.)
"""

from cosim.core.version import __version__

#: the names of cosim.api offered here, imported on first use
API = ("run", "load_scene", "scenes", "component_types", "component_type", "Result", "RecordedEvent",
       "ComponentInfo", "ParameterInfo", "design")

__all__ = ["__version__", *API]


def __getattr__(name: str):
    if name in API:
        from cosim import api   # deferred: the API loads the scene loader, hence the unit registry (pint)
        return getattr(api, name)
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *API})
