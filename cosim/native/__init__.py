"""C sources for the native IDA driver (see cosim.native_backend)."""
