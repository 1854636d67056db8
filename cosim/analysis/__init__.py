"""Measures of solved runs: oscillation cycles, the metrics sweeps compute, work-precision.

Imports the framework below it (core, compiler, io, solver).
"""
