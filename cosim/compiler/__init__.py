"""The compiler: components and connections -> one scaled DAE (assembly), new parameter values
for it (binding), and its C and Python code (code generation).

Imports :mod:`cosim.core` only.
"""
