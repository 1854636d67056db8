"""The compiler: components and connections -> one scaled DAE (assembly), new parameter values
for it (binding), and its C and Python code (code generation).

:mod:`~cosim.compiler.assembly` is the driver of the stages, each a module: ``wiring`` (checks of
names, connections and units; inputs resolved), ``equations`` (the components' equations, checked),
``parameters`` (the parameter slots and their evaluator), ``layout`` (the scaled solver vector and
the model's rows, events and outputs in it), ``kernels`` (element kernels), ``external`` (external
blocks as the compiler sees them), ``jacobian`` (symbolic Jacobian and sparse pattern), ``folding``
(parameter-only subexpressions into slots) and ``system`` (the assembled :class:`System`).
:mod:`~cosim.compiler.binding` gives a system new parameter values; :mod:`~cosim.compiler.codegen`
writes its C and Python model, spelling each operation as :mod:`cosim.core.operations` says.

Imports :mod:`cosim.core` only (never the solver layer).
"""
