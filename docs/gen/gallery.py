"""Write the examples gallery (docs/gallery.md and its figures in docs/gallery/) by running the experiments.

Each entry is an experiment of ``experiments/`` that reproduces a figure of He et al. (2023): the script is
run as a user would (``python experiments/NAME.py ARGS --out DIR``, with the quick arguments where the
script has them), and the figure it writes is shrunk to a small PNG under docs/gallery/ (< 150 kB each).

    python docs/gen/gallery.py [--only NAME ...] [--page-only]

``--page-only`` rewrites docs/gallery.md from the table below without running anything (the figures must
exist); ``make gallery`` runs everything.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "gallery.md"
FIGURES = ROOT / "docs" / "gallery"
MAX_BYTES = 150_000   # per figure: the page ships with the repository
WIDTH = 900           # px of the committed figure


@dataclass(frozen=True)
class Example:
    script: str            # experiments/<script>.py
    args: tuple[str, ...]  # the quick arguments (empty: the script's own defaults are already quick)
    figure: str            # the PNG the script writes into --out
    paper: str             # which figure of the paper (or of its supplement, [SM]) it reproduces
    caption: str

    @property
    def command(self) -> str:
        return " ".join(["python", f"experiments/{self.script}.py", *self.args])


EXAMPLES = (
    Example("pressure_oscillation", ("--duration", "15"), "pressure_oscillation.png", "main text Fig. 7",
            "The pneumatic oscillator: a slow, supply-limited rise and a fast vent through the snapping "
            "valve, switch and membrane fidelities."),
    Example("actuator_extension", (), "actuator_extension.png", "[SM] Fig. S6A",
            "Extension of the fibre-reinforced actuator against pressure, alone and loaded by the body."),
    Example("kirigami_tensile", (), "kirigami_tensile.png", "[SM] Fig. S4B-C",
            "Tensile response of the rotating-squares lattice for several hinge stiffnesses."),
    Example("kirigami_steering", (), "kirigami_steering.png", "[SM] Fig. S5B-D",
            "Constraint-driven steering of the lattice."),
    Example("bending_vs_pressure", ("--quick",), "bending_vs_pressure.png", "[SM] Figs. S7-S8, S11-S13",
            "Bending angle against pressure with rigid constraints (the 4 x 14 body)."),
    Example("crawl_straight", ("--cycles", "6"), "crawl_straight.png", "[SM] Fig. S2",
            "The robot crawling straight, about 1 cm per actuation cycle."),
    Example("lce_kinetics", (), "lce_kinetics.png", "[SM] Fig. S18A",
            "Actuation strain of a CNT-LCE film under a lamp at three distances: light on, then off."),
    Example("strip_length", (), "strip_length.png", "[SM] Figs. S21, S23",
            "Which LCE strip length constrains the body, and the bench force of Fig. S23C."),
    Example("trajectories", (), "trajectories.png", "[SM] Figs. S24-S30",
            "Trajectories with control modules: toward light or heat, away from heat or a solvent."),
    Example("repeatability", ("--runs", "5"), "repeatability.png", "[SM] Fig. S24",
            "Repeatability of a light-steered trajectory over runs with drawn parameters."),
    Example("truth_tables", ("--gates", "XOR"), "truth_tables_XOR.png", "[SM] Figs. S31-S39",
            "A logic gate from control modules (XOR): one trajectory per row of its truth table."),
)


def shrink(src: Path, dst: Path) -> int:
    """Save ``src`` as a palette PNG at most WIDTH px wide; its size in bytes."""
    from PIL import Image   # deferred: pillow comes with matplotlib, needed only here

    img = Image.open(src).convert("RGB")
    if img.width > WIDTH:
        img = img.resize((WIDTH, round(img.height * WIDTH / img.width)), Image.LANCZOS)
    tmp = dst.with_suffix(".tmp.png")
    img.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(tmp, optimize=True)
    os.replace(tmp, dst)
    return dst.stat().st_size


def run(example: Example, out: Path) -> float:
    """Run one experiment into ``out``; its wall time."""
    t0 = time.perf_counter()
    cmd = [sys.executable, str(ROOT / "experiments" / f"{example.script}.py"), *example.args, "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=out)
    if proc.returncode != 0:
        raise RuntimeError(f"{example.command} failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    return time.perf_counter() - t0


def page() -> str:
    lines = ["# Examples gallery", "",
             "<!-- written by `python docs/gen/gallery.py` (`make gallery`); do not edit by hand -->", "",
             "Each figure below is written by one script of `experiments/`, run from the repository's root "
             "with the command shown (the gallery runs them with these quick arguments; without them each "
             "script runs its full study). Every script also takes `--out DIR` (default: the current folder) "
             "and prints its numbers next to the paper's. Sources: [references.md](references.md); the "
             "numbers behind the defaults: [facts.md](facts.md).", ""]
    for ex in EXAMPLES:
        lines += [f"## {ex.script}: {ex.paper}", "", ex.caption, "", f"`{ex.command}`", "",
                  f"![{ex.script}: {ex.paper}](gallery/{ex.script}.png)", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=None, help="experiments to run (default: all)")
    ap.add_argument("--page-only", action="store_true", help="rewrite docs/gallery.md, run nothing")
    args = ap.parse_args(argv)
    known = {ex.script for ex in EXAMPLES}
    unknown = sorted(set(args.only or ()) - known)
    if unknown:
        ap.error(f"--only: {', '.join(unknown)} not in the gallery (known: {', '.join(sorted(known))})")
    FIGURES.mkdir(parents=True, exist_ok=True)
    for ex in EXAMPLES:
        if args.page_only or (args.only is not None and ex.script not in args.only):
            continue
        with tempfile.TemporaryDirectory(prefix="cosim-gallery-") as tmp:
            wall = run(ex, Path(tmp))
            size = shrink(Path(tmp) / ex.figure, FIGURES / f"{ex.script}.png")
        print(f"{ex.command}: {wall:.1f} s, {size / 1e3:.0f} kB", flush=True)
        if size > MAX_BYTES:
            raise RuntimeError(f"docs/gallery/{ex.script}.png is {size} bytes (limit {MAX_BYTES})")
    tmp_page = PAGE.with_suffix(".md.tmp")
    tmp_page.write_text(page(), encoding="utf-8")
    os.replace(tmp_page, PAGE)
    return 0


if __name__ == "__main__":
    sys.exit(main())
