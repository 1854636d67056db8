"""cosim: lumped-parameter co-simulation of electronics-free soft robots (SUNDIALS IDA)."""

__version__ = "0.1.0"


def run(scene, **kwargs):
    """Solve a scene (a path or a :class:`cosim.io.scene.Scene`); see :func:`cosim.solver.simulate.run`."""
    from cosim.solver.simulate import run as _run
    return _run(scene, **kwargs)
