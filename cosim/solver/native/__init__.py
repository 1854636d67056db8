"""C sources for the native IDA driver (see cosim.solver.native.backend)."""
