"""The solver runtime: the problem arrays a session needs, linear-solver plans, external blocks,
the event semantics, the reference (scikit-sundae) and native (C) backends, and the run driver.

Imports :mod:`cosim.core`, :mod:`cosim.compiler` and :mod:`cosim.io`.
"""
