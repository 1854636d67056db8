"""Design study (a): the phototaxis robot's module strip length and valve thresholds such that it comes
within 3 cm of a lamp where the bundled design misses it (CMA-ES, bundled design phototaxis_lamp).

Prints the evaluations per second and the parallel efficiency, checks the design found by a plain run
of the scene file it writes (the same closest approach, bit for bit, and under 3 cm), and counts the
evaluations to reach 3 cm against a plain grid of the same budget. ``--budget`` keeps it small (tests)."""

from __future__ import annotations

import sys

from cosim.design.study import run_study


def main(argv=None) -> int:
    return run_study(__doc__, "phototaxis_lamp", "design_phototaxis", objective="closest_lamp", target=0.03,
                     argv=argv)


if __name__ == "__main__":
    sys.exit(main())
