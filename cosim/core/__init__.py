"""The modelling kernel: expressions, the component protocol, units, errors and the registry.

Imports nothing else of cosim (pint only in :mod:`cosim.core.units`).
"""
