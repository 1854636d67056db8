"""FMI: FMUs of other tools imported as scene components (:mod:`cosim.fmi.importer`), scenes
exported as FMUs (:mod:`cosim.fmi.exporter`, whose C runtime shares the native driver's units).

Imports the framework below it (core, components, compiler, io, solver, analysis).
"""
