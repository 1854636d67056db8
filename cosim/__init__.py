"""cosim: lumped-parameter co-simulation of electronics-free soft robots (SUNDIALS IDA)."""

from cosim.core.version import __version__

__all__ = ["__version__", "run"]


def run(scene, **kwargs):
    """Solve a scene (a path or a :class:`cosim.io.scene.Scene`); see :func:`cosim.solver.simulate.run`."""
    from cosim.solver.simulate import run as _run
    return _run(scene, **kwargs)
