"""Physics of the soft crawler, one concept per module (installed as :mod:`cosim.components`).

Components are written with :mod:`cosim.core.expr` (every function there also accepts plain floats, so
the physics functions here can be checked numerically without a solver) against the protocol of
:mod:`cosim.core.component`. They import only those two and each other: no solver, file format, cache
or units library. What must be solved outside the DAE (the kirigami body's statics) is handed to them
as data by a registered preparer (:mod:`cosim.robot.prepare`).
"""
