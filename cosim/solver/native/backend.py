"""Native (C) solver path for cosim: the public names of its three parts, in one place.

* :mod:`cosim.solver.native.build` -- the toolchain, the compiler flags and the cache of compiled
  driver+model libraries (:func:`build`, :func:`compiler`, :func:`find_sundials`, :func:`cache_dir`);
* :mod:`cosim.solver.native.library` -- the ctypes mirrors of the driver's structs and the
  prototypes of its entry points (:func:`status_codes`);
* :mod:`cosim.solver.native.session` -- :class:`NativeModel` (a loaded library) and
  :class:`NativeSession` (one IDA instance behind the driver's handle).

Only numpy, ctypes and the standard library are used.
"""

from __future__ import annotations

from cosim.solver.native.build import (CFLAGS, DIAG_FLAGS, DRIVER_EXTRA_C, DRIVER_HEADERS, DRIVER_PATH, _built,
                                       _loaded, build, cache_dir, compile_command, compiler, driver_objects,
                                       find_sundials)
from cosim.solver.native.library import LINEAR_SOLVERS, NativeUnavailable, status_codes
from cosim.solver.native.session import NativeModel, NativeSession

__all__ = [
    "NativeUnavailable",
    "NativeModel",
    "NativeSession",
    "find_sundials",
    "compiler",
    "build",
    "cache_dir",
    "compile_command",
    "driver_objects",
    "status_codes",
    "DRIVER_PATH",
    "DRIVER_EXTRA_C",
    "DRIVER_HEADERS",
    "CFLAGS",
    "DIAG_FLAGS",
    "LINEAR_SOLVERS",
    "_built",
    "_loaded",
]
