"""The solver runtime: the problem arrays a session needs, linear-solver plans, external blocks,
the event semantics, the reference (scikit-sundae) and native (C) backends, and the run driver.

* :mod:`~cosim.solver.problem` -- the arrays both backends read (tolerances, patterns, event table);
* :mod:`~cosim.solver.block_plan` -- the bordered block-triangular linear solver's plan;
* :mod:`~cosim.solver.blocks` -- external blocks (native code with the C ABI);
* :mod:`~cosim.solver.abi` -- status codes, ABI version, IC step scales, read from ``native/cosim_model.h``;
* :mod:`~cosim.solver.events` -- the event semantics as plain functions (the rules of ``native/events.c``);
* :mod:`~cosim.solver.reference` -- scikit-sundae's IDA driven by those functions;
* :mod:`~cosim.solver.native` -- the compiled driver;
* :mod:`~cosim.solver.simulate` -- run a scene: assemble, solve in chunks, stream, report.

Imports :mod:`cosim.core`, :mod:`cosim.components` (through the registry), :mod:`cosim.compiler` and
:mod:`cosim.io`.
"""
