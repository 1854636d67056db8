"""Measures of solved runs: :mod:`~cosim.analysis.oscillation` (the valve's cycles, period, rise and
fall), :mod:`~cosim.analysis.metrics` (the registry of per-run metrics sweeps compute; the robot's own
metrics are named there by module path) and :mod:`~cosim.analysis.work_precision` (``cosim bench``).

Imports the framework below it (core, components, compiler, io, solver).
"""
