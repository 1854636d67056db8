"""FMI: FMUs of other tools imported as scene components (:mod:`cosim.fmi.importer`), scenes
exported as FMUs (:mod:`cosim.fmi.exporter`).

Imports the framework below it (core, compiler, io, solver).
"""
