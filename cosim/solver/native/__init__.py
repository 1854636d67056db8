"""The native backend: the scene's generated C model linked with the fixed IDA driver, run through ctypes.

* :mod:`~cosim.solver.native.build` -- toolchain, flags, the on-disk cache, compilation;
* :mod:`~cosim.solver.native.library` -- ctypes mirrors of the driver's structs and its prototypes;
* :mod:`~cosim.solver.native.session` -- a loaded model and one IDA session behind the driver's handle;
* :mod:`~cosim.solver.native.backend` -- their public names in one place.

The C sources beside them (``cosim_model.h``, ``ida_driver.c``, ``events.c``, the linear solvers) are
shared with exported FMUs. Imports the layers below the solver (core, compiler, io) and
:mod:`cosim.solver.abi`.
"""
