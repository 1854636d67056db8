"""The modelling kernel: what every other part of cosim is written in.

* :mod:`~cosim.core.expr` -- the expression graph every equation is written with;
* :mod:`~cosim.core.operations` -- the one table of its operations (arity, value on floats, spelling in
  C, Python, NumPy and text), read by every emitter and evaluator;
* :mod:`~cosim.core.component` -- the component protocol (parameters, states, inputs, equations, events);
* :mod:`~cosim.core.units` -- quantities at the boundary (the only module that imports pint);
* :mod:`~cosim.core.errors` -- the errors users see, each naming where, what and when;
* :mod:`~cosim.core.deadline` -- the one wall-clock limit of a command, checked by every long stage;
* :mod:`~cosim.core.registry` -- component types, adapters, scene sections and preparers, by module path;
* :mod:`~cosim.core.version` -- the package's version.

Imports nothing else of cosim.
"""
