"""FMU import: an FMI 2.0 / 3.0 FMU as a component of the scene (``type = "fmu"``).

* :mod:`cosim.fmi.importer.archive` -- the archive and its ``modelDescription.xml``, checked before any
  native code is loaded (platform, FMI version, binary, corrupt zip, paths that escape);
* :mod:`cosim.fmi.importer.component` -- the component: Model Exchange inside the DAE (states, outputs,
  fmi-ls-dae algebraic variables and residuals, event indicators, time events), Co-Simulation as a
  sampled component with a communication step;
* :mod:`cosim.fmi.importer.native` + ``me_block.c`` -- the native backend's path (C, no Python in the inner loop);
* :mod:`cosim.fmi.importer.fmpy_block` -- the reference backend's path (through fmpy).

An FMU runs native code with the rights of the user who runs the scene. FMU support is the optional
extra ``pip install '.[fmu]'`` (fmpy); without it scenes that use no FMU run as before.
"""

INSTALL_HINT = "FMU support is an optional extra: install it with  pip install '.[fmu]'  (it adds fmpy)"


def fmpy_available() -> bool:
    try:
        import fmpy  # noqa: F401  (a heavy optional dependency: probed, not loaded at import)
    except ImportError:
        return False
    return True
