"""The ``cosim`` command: ``cosim run [SCENE] [-o OUT.nc]``, ``cosim plot OUT.nc``, ``cosim animate OUT.nc``,
``cosim sweep SWEEP.toml``, ``cosim design DESIGN.toml``, ``cosim bench [SCENE]``, ``cosim export-fmu``; and what there is: ``cosim scenes``,
``cosim components``, ``cosim info TYPE``, ``cosim check [SCENE]``, ``cosim --version``."""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import sys
import threading
import warnings
import zipfile
from dataclasses import replace
from pathlib import Path

from cosim.core.deadline import wall_limit
from cosim.core.errors import CosimError, Interrupted, SceneError, SolverError
from cosim.core.version import __version__
from cosim.io.files import check_target, safe_name, same_file

STATS_ORDER = ("steps", "res_evals", "jac_evals", "lin_res_evals", "nonlin_iters", "nonlin_conv_fails",
               "err_test_fails", "root_evals", "n_events", "reinits", "spurious_roots",
               "wall_time", "assembly_time", "build_time", "solve_time", "record_time", "cache_hit", "backend", "fallback")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description="Simulate electronics-free soft robots "
                                "(one DAE per scene, solved with SUNDIALS IDA).")
    p.epilog = EXIT_CODES
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--version", action="version", version=f"cosim {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="solve a scene and write a netCDF file and a PNG plot")
    r.add_argument("scene", nargs="?", default=None,
                   help="scene TOML file, or the name of a bundled scene (default: the bundled 'default')")
    r.add_argument("-o", "--output", help="netCDF file to write (default: <scene name>.nc in the current folder)")
    r.add_argument("--png", metavar="FIGURE",
                   help="plot to write, .png, .svg or .pdf (default: OUT.png next to the netCDF file)")
    r.add_argument("--no-plot", action="store_true", help="do not draw the PNG")
    r.add_argument("--backend", choices=("native", "reference"), help="override [solver].backend")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene value, e.g. --set components.valve.params.fidelity='\"membrane\"' "
                        "or --set solver.rtol=1e-8 (VALUE is TOML)")
    r.add_argument("--stats", action="store_true", help="print the solver statistics")
    r.add_argument("--max-wall", type=float, metavar="SECONDS",
                   help="stop cleanly after this much wall-clock time (partial results kept)")
    _add_model(r)
    _add_force(r)
    pl = sub.add_parser("plot", help="draw a results file (a run's, or a sweep's)")
    pl.add_argument("netcdf", help="a file written by 'cosim run' or 'cosim sweep'")
    pl.add_argument("-o", "--output", help="figure to write, .png, .svg or .pdf (default: next to the netCDF "
                    "file, .png; a robot's trajectory figure beside it, OUT.trajectory.SUFFIX)")
    pl.add_argument("--vars", nargs="+", metavar="GLOB", help="the variables to draw, by name or glob, e.g. "
                    "'gait.*' '*.mass' (default: the panels chosen for the scene)")
    pl.add_argument("--window", nargs=2, type=float, metavar=("T0", "T1"),
                    help="draw only the times T0 <= t <= T1 [s]")
    _add_force(pl)
    an = sub.add_parser("animate", help="draw the robot's crawl (a planar_gait scene) as a GIF")
    an.add_argument("netcdf", help="a file written by 'cosim run'")
    an.add_argument("-o", "--output", help="GIF file, .gif (default: next to the netCDF file)")
    an.add_argument("--fps", type=float, default=20.0, help="frames per second of the GIF (1-50, default 20)")
    an.add_argument("--speed", type=float, default=1.0,
                    help="simulated seconds per second of GIF (default 1; at most 300 frames: a longer run plays "
                         "faster)")
    _add_force(an)
    sub.add_parser("scenes", help="list the bundled scenes with their descriptions")
    _add_discovery_commands(sub)
    _add_sweep_command(sub)
    _add_design_command(sub)
    _add_bench_command(sub)
    _add_export_command(sub)
    return p


def _add_sweep_command(sub) -> None:
    sw = sub.add_parser("sweep", help="run a design sweep (grids, Monte Carlo) on Dask: one results dataset")
    sw.add_argument("sweep", help="sweep TOML file, or the name of a bundled sweep (cosim/scenes/sweeps/)")
    sw.add_argument("-o", "--output", help="netCDF file of the results (default: <sweep name>.nc in the current "
                    "folder; finished cases are kept in <name>.cases/ for resuming)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://host:8786 "
                    "(default: a LocalCluster on this machine)")
    sw.add_argument("--workers", type=int, help="LocalCluster worker processes (default: all cores)")
    sw.add_argument("--batch", type=int, help="cases per Dask task (default: from the number of cases and workers)")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="change the base scene for every case, as the sweep file's [set] (VALUE is TOML), "
                         "e.g. --set experiment.duration='\"60 s\"'")
    sw.add_argument("--fresh", action="store_true", help="recompute every case (ignore the stored ones)")
    _add_force(sw)


def _add_bench_command(sub) -> None:
    bn = sub.add_parser("bench", help="work-precision of a scene: run time against error over a tolerance sweep")
    bn.add_argument("scene", nargs="?", default=None,
                    help="scene TOML file, or the name of a bundled scene (default: the bundled 'default')")
    bn.add_argument("--rtol", action="append", type=float, metavar="RTOL",
                    help="a tolerance to run (repeat; default 1e-4 ... 1e-8 by decades)")
    bn.add_argument("--reference-rtol", type=float, default=None, help="the reference's tolerance (default 1e-10)")
    bn.add_argument("--repeats", type=int, default=3, help="runs per tolerance; the wall is their median (default 3)")
    bn.add_argument("--backend", choices=("native", "reference"), help="override [solver].backend")
    bn.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scene value (VALUE is TOML), e.g. --set experiment.duration='\"30 s\"'")
    bn.add_argument("--peers", action="store_true", help="the peers side by side instead (docs/peers.md)")
    bn.add_argument("--budget", type=float, default=60.0, help="with --peers: wall s per peer run (default 60)")


def _add_export_command(sub) -> None:
    fx = sub.add_parser("export-fmu", help="export a scene, or some of its components, as an FMU (FMI 3.0 or 2.0, "
                        "Model Exchange and Co-Simulation)")
    fx.add_argument("scene", nargs="?", default=None,
                    help="scene TOML file, or the name of a bundled scene (default: the bundled 'default')")
    fx.add_argument("-o", "--output", help="FMU file (default: <identifier>.fmu in the current folder)")
    fx.add_argument("--component", action="append", default=[], metavar="NAME",
                    help="export only this component (repeat for a set); its connections to the rest of the "
                         "scene become FMU inputs and outputs (default: the whole scene)")
    fx.add_argument("--fmi-version", type=int, choices=(2, 3), default=3, help="FMI version (default 3)")
    fx.add_argument("--identifier", help="model identifier (a C name; default from the scene or the components)")
    fx.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scene value before exporting (VALUE is TOML)")
    _add_force(fx)


def _add_model(parser) -> None:
    parser.add_argument("--model", default="full", metavar="MODEL",
                        help="full (default) or averaged: the robot stepped cycle by cycle, one row per cycle")
    parser.add_argument("--cycles", type=int, metavar="N", help="cycles for --model averaged (default: the duration's)")


def _add_design_command(sub) -> None:
    dz = sub.add_parser("design", help="optimise scene values for objectives of a run (CMA-ES, Nelder-Mead, TPE, "
                        "NSGA-II) on the sweep engine: one results dataset and the best design as a scene")
    dz.add_argument("design", help="design TOML file, or the name of a bundled design (cosim/scenes/designs/)")
    dz.add_argument("-o", "--output", help="netCDF file of the evaluations (default: <design name>.nc; the best "
                    "design beside it as OUT.best.toml, evaluations kept in OUT.evaluations.cases/ for resuming)")
    dz.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (default: a LocalCluster)")
    dz.add_argument("--workers", type=int, help="LocalCluster worker processes (default: all cores)")
    dz.add_argument("--budget", type=int, help="override [design].budget (evaluations)")
    dz.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="change the base scene, as the design file's [set] (VALUE is TOML)")
    dz.add_argument("--fresh", action="store_true", help="recompute every evaluation (ignore the stored ones)")
    _add_force(dz)


def _cmd_design(args) -> int:
    import cosim.design as design   # the package (cosim.design the attribute is the API call until imported)
    from cosim.io.scene import overrides_from
    if args.workers is not None and args.workers < 1:
        raise CosimError(f"--workers {args.workers}: expected a positive integer")
    spec = design.load(design.design_path(args.design), overrides_from(args.set))   # every problem first
    if args.budget is not None:
        if not 1 <= args.budget <= 100_000:
            raise CosimError(f"--budget {args.budget}: expected a positive number of evaluations (at most 100000)")
        spec.budget = args.budget
    out = Path(args.output) if args.output else Path.cwd() / f"{safe_name(spec.name)}.nc"
    _guard(check_target(out, "design results"), DESIGN_RESULTS, args.force)
    print(f"design {spec.name}: {spec.method}, {spec.budget} evaluations of {len(spec.parameters)} parameter"
          f"{'s' if len(spec.parameters) > 1 else ''} ({', '.join(p.name for p in spec.parameters)})")
    done = design.run_design(spec, out, scheduler=args.scheduler, workers=args.workers, resume=not args.fresh)
    print(f"{done.run.computed} evaluations computed on {done.run.cluster}, {done.run.reused} taken from the "
          f"store ({done.run.wall_time:.1f} s)")
    if done.best is not None:
        values = ", ".join(f"{p.name} = {x:.6g} {p.unit}" for p, x in zip(spec.parameters, done.best.x))
        metrics = ", ".join(f"{k} = {v:.6g}" for k, v in done.best.metrics.items())
        print(f"best (evaluation {done.best.index}): {values}; {metrics}"
              + ("" if done.best.violation == 0 else f" (violates a constraint by {done.best.violation:.3g})"))
        print(f"wrote {done.scene_file}")
    print(f"wrote {out}")
    return 0


def _add_force(parser) -> None:
    parser.add_argument("--force", action="store_true", help="replace an existing file of another kind (a "
                        "run's or a sweep's results, an FMU) that an output would overwrite")


#: kinds of file an output may replace only with --force when it writes another kind
RUN_RESULTS, SWEEP_RESULTS, FMU, FIGURE = "a run's results", "a sweep's results", "an FMU", "a figure"
DESIGN_RESULTS = "a design's results"
_NETCDF_MAGIC = (b"\x89HDF\r\n\x1a\n", b"CDF\x01", b"CDF\x02", b"CDF\x05")


def _netcdf_kind(path: Path) -> str:
    import netCDF4   # deferred: only when an existing target is a netCDF file
    try:
        with netCDF4.Dataset(path) as nc:
            attrs = set(nc.ncattrs())
            if "design_name" in attrs:
                return DESIGN_RESULTS
            if "sweep_name" in attrs or "metrics" in attrs:
                return SWEEP_RESULTS
            return RUN_RESULTS if "time" in nc.dimensions else "a netCDF file"
    except (OSError, RuntimeError, ValueError):
        return "a netCDF file"


def existing_kind(path) -> str | None:
    """What an existing file holds, when it is a kind an output must not silently replace: a
    run's or a sweep's results (by the file's contents, not its name), another netCDF file, an
    FMU; None for anything else (a figure, a missing file)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError:
        return None
    if head.startswith(_NETCDF_MAGIC):
        return _netcdf_kind(path)
    if head.startswith(b"PK\x03\x04"):
        try:
            with zipfile.ZipFile(path) as z:
                return FMU if "modelDescription.xml" in z.namelist() else None
        except (OSError, zipfile.BadZipFile):
            return None
    return None


def _guard(path, writing: str, force: bool) -> Path:
    """Refuse (unless ``force``) to write ``writing`` over an existing file of another kind
    (:func:`existing_kind`), before anything is computed."""
    kind = existing_kind(path)
    if kind is not None and kind != writing and not force:
        raise CosimError(f"{path} exists and holds {kind}; writing {writing} over it would lose it "
                         f"(give --force to replace it, or -o another name)")
    return Path(path)


#: what ``cosim`` exits with (``main``'s return value)
EXIT_OK, EXIT_INPUT, EXIT_SOLVER, EXIT_INTERRUPT = 0, 2, 3, 130

EXIT_CODES = """exit codes:
  0    done
  2    a usage error or bad input: a scene or --set problem, a missing, unreadable or unwritable file,
       an output that would replace another kind of results file (give --force)
  3    the run did not finish: the solver failed ("error: solver stopped in component ... at t = ...")
       or --max-wall was reached; the rows computed are kept in OUT.partial.nc
  130  interrupted by Ctrl-C (SIGINT) or SIGTERM: a run keeps OUT.partial.nc, a sweep its finished cases
       (an ignored SIGINT, as a background job of a non-interactive shell inherits, stays ignored)"""


def _add_discovery_commands(sub) -> None:
    """The commands that tell what there is: component types, one type's declarations, a scene checked."""
    sub.add_parser("components", help="list the component types a scene may name, with one line each")
    info = sub.add_parser("info", help="one component type: its parameters (unit, default, bounds, source), "
                          "inputs and outputs")
    info.add_argument("type", metavar="TYPE", help="a component type, as a scene's type = \"...\"")
    ck = sub.add_parser("check", help="validate and assemble a scene without solving it: its unknowns, events "
                        "and what would be recorded")
    ck.add_argument("scene", nargs="?", default=None,
                    help="scene TOML file, or the name of a bundled scene (default: the bundled 'default')")
    ck.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scene value (VALUE is TOML), as for 'cosim run'")


def _scene_path(arg: str | None) -> Path:
    """A scene file (a .toml name, an existing file or a path), else the name of a bundled scene."""
    from cosim import api   # deferred: the API loads the scene loader, hence the unit registry (pint)
    return api.scene_path(arg)


def _print_stats(result) -> None:
    stats = result.attrs["stats"]
    print(f"solver statistics ({result.attrs['backend']} backend"
          + (f"; {result.attrs['backend_fallback']}" if result.attrs["backend_fallback"] else "") + "):")
    for key in STATS_ORDER:
        if key in stats and stats[key] not in ("", None):
            value = stats[key]
            text = f"{value:.4f} s" if isinstance(value, float) and key.endswith("time") else str(value)
            print(f"  {key:<18} {text}")
    steps = stats.get("steps")
    if steps:
        print(f"  {'us_per_step':<18} {1e6 * stats['solve_time'] / steps:.3f}")


def _print_warnings(caught) -> None:
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)


def _cmd_run(args) -> int:
    # deferred, as every command's layers: numpy and the model stack are not for `cosim --help`
    from cosim.io import scene as scene_io
    from cosim.solver.simulate import run
    from cosim.robot.averaged import check_model
    check_model(args.model)               # before the scene is read
    if args.max_wall is not None and not (math.isfinite(args.max_wall) and args.max_wall > 0):
        raise CosimError(f"--max-wall {args.max_wall}: expected a positive number of seconds")
    with warnings.catch_warnings(record=True) as load_warnings:   # e.g. a loose rtol, an ambient mismatch
        warnings.simplefilter("always")
        sc = scene_io.load(_scene_path(args.scene), scene_io.overrides_from(args.set))
    _print_warnings(load_warnings)
    out = Path(args.output) if args.output else Path.cwd() / f"{safe_name(sc.name)}.nc"
    if args.model == "averaged" or args.cycles is not None:
        return _run_averaged(args, sc, out)
    png = None if args.no_plot else (Path(args.png) if args.png else out.with_suffix(".png"))
    if png is not None and same_file(png, out):
        raise CosimError(f"the PNG and the netCDF file would be the same file ({out}); give --png another name")
    check_target(out, "netCDF file")     # before anything is solved
    _guard(out, RUN_RESULTS, args.force)
    if png is not None:
        from cosim.io.plot import figure_format   # deferred: matplotlib, only when a plot is drawn
        figure_format(png)               # png, svg or pdf, before anything is solved
        _guard(check_target(png, "plot"), FIGURE, args.force)
    trajectory = _trajectory_path(sc, png, out)
    if trajectory is not None:
        _guard(trajectory, FIGURE, args.force)
    caught: list = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with _progress(sc.experiment.duration) as progress:
                result = run(sc, backend=args.backend, output=out,   # streamed to the file as computed
                             max_wall=args.max_wall, progress=progress)
    except CosimError as exc:
        _report_stopped(exc, out, args.stats, caught)
        raise
    _print_warnings(caught)
    print(f"wrote {out}")
    _stop_if_signalled()       # not on to the plots and summaries
    rows = int(result.attrs["stats"].get("n_done", 0))
    if png is not None and rows <= READ_BACK_ROWS:
        _draw(sc, out, png, trajectory)
    elif png is not None:
        print(f"{rows} rows: no plot drawn from the file (use 'cosim plot')")
    _print_summaries(sc, out)
    if args.stats:
        _print_stats(result)
    return 0


def _run_averaged(args, sc, out) -> int:
    """``cosim run --model averaged``: the cycle-averaged robot into the netCDF file ``out``."""
    from cosim import api   # deferred, as every command's layers
    if args.max_wall is not None:
        raise CosimError("--max-wall: not supported with --model averaged")
    check_target(out, "netCDF file")
    _guard(out, RUN_RESULTS, args.force)
    ds = api.run(sc, backend=args.backend, model=args.model, cycles=args.cycles, output=out)
    print(f"wrote {out}: {ds.sizes['cycle']} cycles ({ds.attrs['n_computed']} computed, {ds.attrs['n_reused']} "
          f"reused, {ds.attrs['n_fallback']} fallback) in {ds.attrs['wall_time']:.2f} s; final pose x "
          f"{float(ds['x'][-1]):.4g} m, y {float(ds['y'][-1]):.4g} m, heading {math.degrees(float(ds['heading'][-1])):.4g} deg")
    return 0


def _report_stopped(exc, out, stats, caught) -> None:
    """A run stopped or failed: its warnings (e.g. a chatter warning before it stopped), its statistics
    if asked, and where its partial results are."""
    from cosim.io.results import partial_path   # deferred: the results module imports netCDF4
    _print_warnings(caught)
    partial = getattr(exc, "partial", None)
    if partial is not None and stats:
        _print_stats(partial)
    kept = partial_path(out)
    if kept.exists():
        print(f"partial results written to {kept}", file=sys.stderr)


def _draw(sc, out, png, trajectory) -> None:
    """The plot (and a gait's trajectory figure) of the written file, opened lazily: the figures read
    the variables they draw."""
    from cosim.io.plot import plot_dataset       # deferred: matplotlib, only when a plot is drawn
    from cosim.io.results import open_results    # deferred: xarray
    with open_results(out) as ds:
        print(f"wrote {plot_dataset(ds, png, title=sc.name)}")
        if trajectory is not None:
            _write_trajectory(ds, trajectory, sc.name, out)


#: above this many output rows `cosim run` draws no plot of its file (the summaries are always printed)
READ_BACK_ROWS = 2_000_000


def _trajectory_path(sc, png, out) -> Path | None:
    """A scene with a planar_gait gets a trajectory figure beside its plot, in the plot's format:
    OUT.trajectory.png for OUT.png (svg, pdf alike); none with --no-plot."""
    if png is None or not any(c.type_name == "planar_gait" for c in sc.components):
        return None
    path = png.with_suffix(".trajectory" + png.suffix)   # the plot's format (png, svg or pdf)
    if same_file(path, out):
        raise CosimError(f"the trajectory figure and the netCDF file would be the same file ({out}); "
                         f"give -o or --png another name")
    return check_target(path, "trajectory figure")


def _write_trajectory(ds, path, title, nc) -> None:
    """The run succeeded and its file is written: a figure that cannot be drawn is a warning."""
    from cosim.robot.view import trajectory_figure
    try:
        print(f"wrote {trajectory_figure(ds, path, title=title, source=str(nc))}")
    except (CosimError, OSError, ValueError, KeyError) as exc:
        print(f"warning: no trajectory figure: {exc}", file=sys.stderr)


@contextlib.contextmanager
def _progress(t_end: float):
    """A progress bar in simulated seconds on a terminal, shown once a run has taken 2 s; nothing
    when stderr is not a terminal (logs, CI, pipes)."""
    if not sys.stderr.isatty():
        yield None
        return
    from tqdm import tqdm
    bar = tqdm(total=t_end, unit="s", unit_scale=True, desc="simulated", delay=2.0, leave=False,
               file=sys.stderr, bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.4g}/{total:.4g} s "
                                           "[{elapsed}<{remaining}]")
    try:
        yield lambda t, total: bar.update(max(0.0, min(t, total) - bar.n))
    finally:
        bar.close()


def _print_summaries(sc, out) -> None:
    """The components' findings about the run (warnings: a stall, a lost mode), then their lines about
    it (a gait's distance, a bistable valve's cycles), read from the written file ``out`` a variable at
    a time (a long run is never loaded whole)."""
    from cosim.analysis.oscillation import summaries   # deferred: it reads the file with netCDF4
    from cosim.io.results import StoredResult           # deferred: netCDF4
    from cosim.solver.simulate import diagnose          # deferred: the model stack (numpy)
    stored = StoredResult(out)
    with warnings.catch_warnings(record=True) as found:
        warnings.simplefilter("always")
        diagnose(sc.components, stored)
    _print_warnings(found)
    for name, line in summaries(sc.components, stored):
        print(f"{name}: {line}")


def _cmd_sweep(args) -> int:
    from cosim import sweep
    for flag, value in (("--workers", args.workers), ("--batch", args.batch)):
        if value is not None and value < 1:
            raise CosimError(f"{flag} {value}: expected a positive integer")
    from cosim.io.scene import overrides_from
    spec = sweep.load(sweep.sweep_path(args.sweep), overrides_from(args.set))   # every problem before anything runs
    out = Path(args.output) if args.output else Path.cwd() / f"{safe_name(spec.name)}.nc"
    _guard(check_target(out, "sweep results"), SWEEP_RESULTS, args.force)
    print(f"sweep {spec.name}: {len(spec.cases)} cases over {' x '.join(map(str, spec.shape)) or '1'} "
          f"({', '.join(spec.dim_names) or 'no axes'})")
    with _case_progress() as progress:
        done = sweep.run_sweep(spec, out, scheduler=args.scheduler, workers=args.workers, batch=args.batch,
                               resume=not args.fresh, progress=progress)
    print(f"{done.computed} cases computed on {done.cluster}, {done.reused} taken from {sweep.store_dir(out)}; "
          f"{done.count('ok')} ok, {done.count('failed')} failed, {done.count('refused')} refused"
          + (f", {done.count('lost')} lost" if done.count("lost") else "") + f" ({done.wall_time:.1f} s)")
    shown = [r for r in done.records.values() if r["status"] != "ok"][:3]
    for rec in shown:
        print(f"  {rec['status']} case {rec['hash']}: {rec['error'].splitlines()[-1].strip()}", file=sys.stderr)
    print(f"wrote {out}")
    return 0


@contextlib.contextmanager
def _case_progress():
    """A progress bar in cases on a terminal; nothing when stderr is not a terminal."""
    if not sys.stderr.isatty():
        yield None
        return
    from tqdm import tqdm
    bar = tqdm(unit="case", desc="cases", leave=False, file=sys.stderr)
    try:
        def update(done, total):
            bar.total = total
            bar.update(done - bar.n)
        yield update
    finally:
        bar.close()


def _cmd_bench(args) -> int:
    if args.peers:
        return _cmd_bench_peers(args)
    from cosim.analysis import work_precision as bench
    from cosim.io import scene as scene_io
    sc = scene_io.load(_scene_path(args.scene), scene_io.overrides_from(args.set))
    if args.backend:
        sc = replace(sc, solver=replace(sc.solver, backend=args.backend))
    reference = bench.REFERENCE_RTOL if args.reference_rtol is None else args.reference_rtol
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rows = bench.work_precision(sc, args.rtol or bench.RTOLS, reference, args.repeats)
    _print_warnings(caught)
    print(f"{sc.name}: {sc.experiment.duration:g} s simulated, {sc.solver.backend} backend")
    print(bench.table(rows, reference))
    return 0


def _cmd_bench_peers(args) -> int:
    from cosim.analysis import work_precision as bench
    from cosim.analysis.peers import runner
    from cosim.fmi.exporter import export_fmu
    if args.scene or args.set or args.backend:
        raise SceneError([("--peers", "runs its own cases: expected no scene, --set or --backend with it")])
    problems = bench.check_rtols([float(r) for r in args.rtol or runner.RTOLS], runner.REFERENCE_RTOL)
    if not (math.isfinite(args.budget) and args.budget > 0):
        problems.append(("--budget", f"{args.budget!r}: expected a positive number of seconds"))
    if args.repeats < 1:
        problems.append(("--repeats", f"{args.repeats!r}: expected at least 1"))
    if problems:
        raise SceneError(problems)
    print("\n".join(runner.HEADER))
    runner.sweep(rtols=[float(r) for r in args.rtol or runner.RTOLS], repeats=args.repeats, budget=args.budget,
                 make_fmu=lambda sc, path: export_fmu(sc, path))
    return 0


def _cmd_export_fmu(args) -> int:
    from cosim.io import scene as scene_io
    from cosim.fmi.exporter import export_fmu
    from cosim.fmi.exporter.build import model_identifier
    sc = scene_io.load(_scene_path(args.scene), scene_io.overrides_from(args.set))
    ident = args.identifier or model_identifier(sc, args.component or None)
    out = Path(args.output) if args.output else Path.cwd() / f"{ident}.fmu"
    _guard(out, FMU, args.force)
    path = export_fmu(sc, out, components=args.component or None, fmi_version=args.fmi_version, identifier=ident)
    print(f"wrote {path} (FMI {args.fmi_version}.0, Model Exchange and Co-Simulation, model identifier {ident})")
    return 0


def _print_listing(listed: dict) -> None:
    """One line per name: the name, padded, then its one-line description."""
    width = max(map(len, listed))
    for name, description in listed.items():
        print(f"{name:<{width}}  {description}")


def _cmd_scenes(args) -> int:
    from cosim import api   # deferred: the API loads the model stack (numpy, the scene loader)
    _print_listing(api.scenes())
    return 0


def _cmd_components(args) -> int:
    from cosim import api   # deferred: the API loads the model stack (numpy, the scene loader)
    _print_listing({name: info.summary for name, info in api.component_types().items()})
    print("\n'cosim info TYPE' lists a type's parameters, inputs and outputs")
    return 0


def _cmd_info(args) -> int:
    from cosim import api   # deferred: the API loads the scene loader, hence the unit registry (pint)
    info = api.component_type(args.type)
    print(f"{info.type}: {info.summary}")
    if info.note:
        print(f"  ({info.note})")
    print("parameters (SI units):" if info.parameters else "parameters: none")
    for p in info.parameters.values():
        default = "required" if p.required else f"default {p.default!r}"
        limits = "; " + (f"one of {', '.join(map(repr, p.choices))}" if p.choices else p.bounds) \
            if p.choices or p.bounds else ""
        print(f"  {p.name} [{p.unit or 'text'}]: {default}{limits}: {p.doc}"
              + (f" (source: {p.source})" if p.source else ""))
    for title, items in (("inputs", info.inputs), ("outputs", info.outputs)):
        if not info.note:
            print(f"{title}:" if items else f"{title}: none")
        for v in items:
            print(f"  {v.name} [{v.unit}]: {v.description}")
    return 0


def _cmd_check(args) -> int:
    from cosim.io import scene as scene_io   # deferred: the scene loader imports the unit registry
    from cosim.compiler.assembly import assemble        # deferred: the compiler is heavy
    from cosim.solver.simulate import columns           # deferred: the solver is heavy
    with warnings.catch_warnings(record=True) as load_warnings:   # e.g. a loose rtol
        warnings.simplefilter("always")
        sc = scene_io.load(_scene_path(args.scene), scene_io.overrides_from(args.set))
    _print_warnings(load_warnings)
    system = assemble(sc.components, sc.connections, record=sc.experiment.record)
    kinds = [v.kind for v in system.variables]
    print(f"scene {sc.name} ({sc.path}): {sc.description}")
    print(f"  {len(sc.components)} components, {len(sc.connections)} connections")
    if system.skipped:
        print(f"  {len(system.skipped)} components skipped (not assembled):")
        for name, why in system.skipped:
            print(f"    {name}: {why}")
    print(f"  {system.n} unknowns: {kinds.count('state')} states, {kinds.count('algebraic')} algebraic")
    _print_events(system)
    recorded = columns(system, sc.experiment.record)
    print(f"  {len(recorded)} variables recorded every {sc.experiment.output_interval:g} s over "
          f"{sc.experiment.duration:g} s:")
    for c in recorded:
        size = f"[{c.spec.size}]" if c.spec.size is not None else ""
        print(f"    {c.spec.name}{size} [{c.spec.unit}] ({c.spec.kind})")
    print("ok: the scene is valid and assembles (nothing was solved)")
    return 0


def _print_events(system) -> None:
    """The events a run watches: each component's root events (with their direction) and scheduled ones."""
    print(f"  {system.n_root_events} events, {len(system.events) - system.n_root_events} scheduled:")
    direction = {1: "rising", -1: "falling", 0: "either way"}
    for ev in system.events:
        when = f"at t = {ev.time:g} s" if ev.time is not None else direction.get(ev.direction, str(ev.direction))
        print(f"    {ev.component}.{ev.name} ({when})")


def _cmd_plot(args) -> int:
    from cosim.io.plot import figure_format, plot_dataset
    from cosim.io.results import open_results
    nc = Path(args.netcdf)
    if not nc.is_file():
        raise CosimError(f"cannot plot {nc}: no such file")
    target = nc.with_suffix(".png") if args.output is None else Path(args.output)
    if same_file(target, nc):
        raise CosimError(f"cannot plot {nc} onto itself; give -o another name")
    figure_format(target)                 # before anything is read or drawn
    _guard(check_target(target, "plot"), FIGURE, args.force)
    try:
        ds = open_results(nc)             # lazily: only what is drawn is read
    except (OSError, ValueError) as exc:
        raise CosimError(f"cannot read {nc}: {exc} (expected a netCDF file written by 'cosim run')") from None
    with ds:
        if "design_name" in ds.attrs:       # a design's evaluations: cosim.design.plot draws them
            from cosim.design.plot import plot_design
            print(f"wrote {plot_design(ds, target, title=nc.name)}")
            return 0
        try:
            out = plot_dataset(ds, target, variables=args.vars, window=args.window,
                               title=ds.attrs.get("scene_name") or nc.name)
        except CosimError:
            raise
        except OSError as exc:
            raise CosimError(f"cannot write {target}: {exc}") from None
        except (ValueError, KeyError) as exc:
            raise CosimError(f"cannot plot {nc}: {exc} (expected a results file written by 'cosim run' or "
                             f"'cosim sweep')") from None
        print(f"wrote {out}")
        if args.vars is None:
            _replot_trajectory(ds, target, args.window, nc, args.force)
    return 0


def _replot_trajectory(ds, target: Path, window, nc: Path, force: bool) -> None:
    """``cosim plot`` of a robot's run also redraws its trajectory figure, OUT.trajectory.SUFFIX."""
    from cosim.io.plot import robot_gait, time_window
    if robot_gait(ds) is None:
        return
    path = target.with_suffix(".trajectory" + target.suffix)
    if same_file(path, nc):
        raise CosimError(f"the trajectory figure and {nc} would be the same file; give -o another name")
    _guard(check_target(path, "trajectory figure"), FIGURE, force)
    _write_trajectory(time_window(ds, window) if window else ds, path, ds.attrs.get("scene_name") or nc.name, nc)


def _cmd_animate(args) -> int:
    from cosim.io.plot import figure_format
    from cosim.io.results import open_results
    from cosim.robot.view import animate
    nc = Path(args.netcdf)
    if not nc.is_file():
        raise CosimError(f"cannot animate {nc}: no such file")
    gif = nc.with_suffix(".gif") if args.output is None else Path(args.output)
    if same_file(gif, nc):
        raise CosimError(f"cannot animate {nc} onto itself; give -o another name")
    figure_format(gif, ("gif",), "animation")   # before anything is read or drawn
    try:
        ds = open_results(nc)      # lazily: only the pose and shape variables are read
    except (OSError, ValueError) as exc:
        raise CosimError(f"cannot read {nc}: {exc} (expected a netCDF file written by 'cosim run')") from None
    _guard(check_target(gif, "animation"), "an animation", args.force)
    try:
        with ds:
            info = animate(ds, gif, fps=args.fps, speed=args.speed, source=str(nc))
    except OSError as exc:
        raise CosimError(f"cannot write {gif}: {exc}") from None
    except (ValueError, KeyError) as exc:
        raise CosimError(f"cannot animate {nc}: {exc} (expected a results file written by 'cosim run')") from None
    print(f"wrote {info.path} ({info.frames} frames of {info.size[0]} x {info.size[1]} at {info.fps:g} fps, "
          f"{info.speed:.3g} simulated s per s)")
    return 0


def _exiting() -> None:
    """After an interrupt the results are safe and the process is leaving: further Ctrl-C or SIGTERM
    (a user pressing again) must not kill it half-way through printing or interpreter shutdown."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _on_signal(signum, frame):
    """Ctrl-C and SIGTERM: a running solve stops after its chunk (partial results kept, exit 130), a
    running sweep after the results in hand are stored; before or after them, the command stops at once.

    Nothing is imported here: a signal that lands while a command imports its layers would import
    them again from inside the half-initialised ones (a circular ImportError, not an interrupt). A
    solve or a sweep runs only once its module is imported, so a module not there has none running.

    The signal is remembered before anything else: the KeyboardInterrupt raised here can land where
    Python drops it (a weakref callback, a finaliser), and a solve handed the request can end first."""
    _signalled.set()
    for module in ("cosim.solver.simulate", "cosim.sweep.runner"):
        stop = getattr(sys.modules.get(module), "request_stop", None)   # None: not (fully) imported
        if stop is not None and stop():
            return
    raise KeyboardInterrupt


#: SIGINT or SIGTERM arrived during the command
_signalled = threading.Event()


def _stop_if_signalled() -> None:
    """A signal that was not acted on (a solve or a sweep handed it ended first, or its
    KeyboardInterrupt was dropped by Python): what was computed is complete and closed; stop now."""
    if _signalled.is_set():
        raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = {}
    if main_thread:
        for sig in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(sig) is not signal.SIG_IGN:   # an ignored Ctrl-C (a background job) stays ignored
                previous[sig] = signal.signal(sig, _on_signal)
    try:
        return _dispatch(args)
    except Exception:
        # a signal's KeyboardInterrupt raised inside a module being imported can surface as another
        # error (Python wraps it, e.g. a RuntimeError from a class's __set_name__): it was the signal
        if not _signalled.is_set():
            raise
        _exiting()
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPT
    finally:
        for sig, handler in previous.items():
            if signal.getsignal(sig) is _on_signal:
                signal.signal(sig, handler)


def _dispatch(args) -> int:
    commands = {"run": _cmd_run, "plot": _cmd_plot, "animate": _cmd_animate, "sweep": _cmd_sweep,
                "design": _cmd_design,
                "export-fmu": _cmd_export_fmu, "bench": _cmd_bench, "scenes": _cmd_scenes,
                "components": _cmd_components, "info": _cmd_info, "check": _cmd_check}
    _signalled.clear()
    try:
        if args.command in commands:
            with wall_limit(getattr(args, "max_wall", None)):   # --max-wall bounds loading and assembly too
                code = commands[args.command](args)
            _stop_if_signalled()
            return code
    except Interrupted as exc:
        if exc.by_signal:
            _exiting()
        print(f"stopped: {exc}", file=sys.stderr)
        return EXIT_INTERRUPT if exc.by_signal else EXIT_SOLVER
    except KeyboardInterrupt:
        _exiting()
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPT
    except SolverError as exc:   # the input was accepted: the integration failed
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_SOLVER
    except CosimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as exc:  # e.g. an output folder that cannot be written
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
