"""Design study (b): the straight crawler's valve thresholds and air supply for the fastest crawl under
a cap on the air used, as a front of speed against air used (NSGA-II, bundled design crawler_front).

Prints the evaluations per second and the parallel efficiency on the cluster, checks the fastest design
under the cap by a plain run of the scene file it writes (the same speed, bit for bit), and counts the
evaluations each search needs to reach 98 % of the best speed found against a plain grid of the same
budget. ``--budget`` keeps it small (tests)."""

from __future__ import annotations

import sys

from cosim.design.study import run_study


def main(argv=None) -> int:
    return run_study(__doc__, "crawler_front", "design_crawler", objective="speed", reach=0.98, argv=argv)


if __name__ == "__main__":
    sys.exit(main())
