"""Physics of the soft crawler, one concept per module.

Components are written with :mod:`cosim.core.expr` (every function there also accepts plain
floats, so the physics functions here can be checked numerically without a solver).
Nothing in this package imports a solver, a file format or a units library.
"""
