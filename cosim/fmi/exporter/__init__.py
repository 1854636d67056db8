"""FMU export: a scene, or a subset of its components, as an FMI 3.0 or 2.0 FMU with Model Exchange
and Co-Simulation, generated from the simulator's own equations (cosim.compiler.codegen's C model, the same
Jacobian, events and IDA driver). See :func:`export_fmu`."""

from cosim.fmi.exporter.build import ExportError, export_fmu, export_fmus

__all__ = ["export_fmu", "export_fmus", "ExportError"]
