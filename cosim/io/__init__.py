"""Input and output: scene files, run records, results datasets and netCDF files, atomic file
writing, quick-look plots.

Imports :mod:`cosim.core` and :mod:`cosim.compiler` (a scene is assembled on load).
"""
