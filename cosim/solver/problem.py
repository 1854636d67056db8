"""What a solver session needs, as arrays: one description shared by both backends.

:func:`make_problem` turns an assembled :class:`~cosim.compiler.assembly.System`, the solver settings and
the output grid into a :class:`Problem`: tolerances, the Jacobian pattern and the linear solver
chosen from it, the event table (one action per event: mode transitions, resets, block
updates) and the scheduled times, the runtime parameters and the element tables. The native
driver receives exactly these arrays; the reference backend interprets the same table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.core.errors import SceneError
from cosim.solver import block_plan

#: below this many unknowns a dense matrix is cheapest whatever the pattern
DENSE_MAX = 40
LINEAR_SOLVERS = ("auto", "dense", "band", "sparse", "block")


@dataclass
class Problem:
    n: int
    n_modes: int
    n_outputs: int
    n_root_events: int
    n_out: int
    t0: float
    dt: float
    t_end: float
    rtol: float
    atol: np.ndarray
    id: np.ndarray
    first_step: float
    min_step: float
    max_step: float
    calc_init_dt: float
    max_order: int
    max_nonlin_iters: int
    max_conv_fails: int
    max_num_steps: int
    linear_solver: str
    mu: int
    ml: int
    ordering: int
    colptr: np.ndarray
    rowidx: np.ndarray
    ev_direction: np.ndarray
    ev_action: np.ndarray
    te_time: np.ndarray
    te_action: np.ndarray
    act_slot: np.ndarray
    act_trans_start: np.ndarray
    act_trans_count: np.ndarray
    trans_from: np.ndarray
    trans_to: np.ndarray
    act_reset: np.ndarray
    act_block: np.ndarray
    chatter_window: float
    chatter_warn: int
    chatter_max: int
    max_events: int
    params: np.ndarray
    nominal: np.ndarray
    row_nominal: np.ndarray
    element_tables: tuple
    blocks: tuple
    act_chatter: np.ndarray | None = None   # chatter group per action; None: the mode slots
    n_chatter_groups: int | None = None
    block_plan: object = None               # cosim.solver.block_plan.BlockPlan for linear_solver "block"
    max_recoveries: int = 0                 # recovery restarts allowed (SolverSettings.max_recoveries)
    nonlin_conv_coef: float = 0.0           # IDASetNonlinConvCoef (0: IDA's default, 0.33)
    newton_rate_floor: float = 0.0          # floor of Newton's rate constant (0: IDA's own test)

    @property
    def nnz(self) -> int:
        return int(self.colptr[-1])

    @property
    def chatter_groups(self) -> np.ndarray:
        return np.asarray(self.act_slot if self.act_chatter is None else self.act_chatter, dtype=np.int32)

    @property
    def n_chatter(self) -> int:
        return self.n_modes if self.n_chatter_groups is None else int(self.n_chatter_groups)

    def output_time(self, k: int) -> float:
        """Output time k, as the driver computes it."""
        return self.t_end if k >= self.n_out - 1 else self.t0 + k * self.dt


def output_count(duration: float, interval: float) -> int:
    """Number of output rows: every ``interval`` from the start, and the end (``duration`` after it)."""
    n = int(np.floor(duration / interval * (1 + 1e-12)))
    return n + 1 if duration - n * interval <= 1e-9 * interval else n + 2


def choose_linear_solver(system, requested: str = "auto") -> tuple[str, int, int]:
    """(solver, upper, lower bandwidth). ``auto``: dense for small systems, band when the
    pattern is narrow, else sparse (SuperLU_MT with its COLAMD fill-reducing ordering); the
    bordered block-triangular solver instead when the pattern has its structure and its
    factorisation costs less than half the band LU's (:mod:`cosim.solver.block_plan`)."""
    mu, ml = system.bandwidths()
    if requested != "auto":
        return requested, mu, ml
    n = system.n
    if n <= DENSE_MAX:
        return "dense", mu, ml
    bp = _plan_of(system)
    if bp is not None and block_plan.cost(bp) < 0.5 * block_plan.band_cost(n, mu, ml):
        return "block", mu, ml
    # band up to a quarter of n wide: the 4 x 14 kirigami lattice (n = 354, width 56) takes 93 us per
    # step with band against about 2 ms with SuperLU_MT on this (shared, 2-core) machine
    if (mu + ml + 1) <= max(8, n // 4):
        return "band", mu, ml
    return "sparse", mu, ml


def make_problem(system, settings, duration: float, interval: float, t0: float = 0.0) -> Problem:
    """The solver's problem of ``system``: a run of ``duration`` seconds from ``t0`` (to ``t0 +
    duration``), an output row every ``interval`` from ``t0`` and at the end."""
    events = system.events
    n_root = system.n_root_events
    slot, start, count, frm, to, reset, block = [], [], [], [], [], [], []
    for ev in events:
        slot.append(ev.mode_slot)
        start.append(len(frm))
        count.append(len(ev.transitions))
        frm += [int(a) for a, _ in ev.transitions]
        to += [int(b) for _, b in ev.transitions]
        reset.append(ev.reset)
        block.append(ev.block)
    timed = events[n_root:]
    groups = _chatter_groups(events, len(system.mode0))
    solver, mu, ml = choose_linear_solver(system, getattr(settings, "linear_solver", "auto"))
    i32 = lambda a: np.asarray(a, dtype=np.int32)  # noqa: E731
    return Problem(
        n=system.n, n_modes=len(system.mode0), n_outputs=len(system.outputs), n_root_events=n_root,
        n_out=output_count(duration, interval), t0=float(t0), dt=float(interval), t_end=float(t0) + float(duration),
        rtol=settings.rtol, atol=np.full(system.n, settings.atol_fraction), id=system.id,
        first_step=settings.first_step, min_step=settings.min_step, max_step=settings.max_step,
        calc_init_dt=settings.calc_init_dt, max_order=settings.max_order,
        max_nonlin_iters=settings.max_nonlin_iters, max_conv_fails=settings.max_conv_fails,
        max_num_steps=settings.max_num_steps, linear_solver=solver, mu=mu, ml=ml, ordering=3,
        colptr=i32(system.colptr), rowidx=i32(system.rowidx),
        ev_direction=i32([ev.direction for ev in events[:n_root]]), ev_action=i32(range(n_root)),
        te_time=np.array([ev.time for ev in timed], dtype=float), te_action=i32(range(n_root, len(events))),
        act_slot=i32(slot), act_trans_start=i32(start), act_trans_count=i32(count), trans_from=i32(frm),
        trans_to=i32(to), act_reset=i32(reset), act_block=i32(block),
        chatter_window=settings.chatter_window, chatter_warn=settings.chatter_warn,
        chatter_max=settings.chatter_max, max_events=settings.max_events,
        params=system.params, nominal=system.nominal, row_nominal=system.row_nominal,
        element_tables=system.elements, blocks=system.blocks,
        act_chatter=np.asarray(groups, dtype=np.int32),
        n_chatter_groups=max([len(system.mode0) - 1] + groups) + 1,
        block_plan=_block_plan(system) if solver == "block" else None,
        max_recoveries=getattr(settings, "max_recoveries", 0),
        nonlin_conv_coef=getattr(settings, "nonlin_conv_coef", 0.0),
        newton_rate_floor=getattr(settings, "newton_rate_floor", 0.0))


def _plan_of(system):
    """The system's bordered block plan (None: no such structure), made once per system: the choice of
    the solver and every run and rerun of the same system share it."""
    cache = system.__dict__
    if "_block_plan" not in cache:
        cache["_block_plan"] = block_plan.for_system(system)
    return cache["_block_plan"]


def _block_plan(system):
    bp = _plan_of(system)
    if bp is None:
        raise SceneError([("solver.linear_solver", "'block': this system has no bordered block-triangular "
                           "structure (no component large enough to form the interior, or one strongly "
                           "connected interior); expected 'auto', 'dense', 'band' or 'sparse'")])
    return bp


def _chatter_groups(events, n_modes: int) -> list[int]:
    """The chatter guard counts mode changes per mode slot, and the logged root events of a
    component without a mode change (a membrane's crossings, a block's indicators) per component;
    scheduled events are never chatter."""
    extra: dict[str, int] = {}
    out = []
    for ev in events:
        if ev.time is not None:
            out.append(-1)
        elif ev.mode_slot >= 0:
            out.append(ev.mode_slot)
        else:
            out.append(extra.setdefault(ev.component, n_modes + len(extra)))
    return out
