"""The event semantics of a session, as small functions on plain data.

One step of a session is: choose the stop time (:func:`stop_time`), let IDA integrate to the next
output time, then, by what IDA returned, either restart after a failed step (:func:`recovery_due`,
:func:`recover`), act on the roots that fired (:func:`handle_roots`) or on the scheduled times
reached (:func:`handle_stop_time`), and decide whether an output row is due at the time reached
(:func:`row_due`). Every event goes through :func:`apply_event`: the mode transition of its action
(:func:`mode_target`), its state reset, its external block's update, the event-log capacity and the
chatter guard (:func:`chatter_count`, :func:`chatter_verdict`).

These are the rules of the native driver (``cosim/solver/native/ida_driver.c``), in its order; the
reference backend (:mod:`cosim.solver.reference`) composes them around scikit-sundae's IDA. The
functions see the problem's event table (:class:`cosim.solver.problem.Problem`), numpy state
vectors, the driver state of :class:`EventState` and, for what an action does to the model, an
:class:`Actions` object; nothing here knows the solver.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Protocol

import numpy as np

from cosim.solver.abi import BLOCK_FAILED, CHATTER, EVENT_LOG_FULL

#: IDASolve's return flags that the event rules read
TSTOP_RETURN, ROOT_RETURN = 1, 2
#: IDA gave up on a step (error test, corrector): a recovery restart may follow
ERR_FAIL, CONV_FAIL = -3, -4


class Actions(Protocol):
    """What an event's action does to the model besides its mode (the model's and blocks' code)."""

    def reset(self, index: int, t: float, y: np.ndarray, yp: np.ndarray, modes: list) -> None:
        """Apply state reset ``index`` to y (in place)."""

    def block_update(self, block: int, t: float, y: np.ndarray, yp: np.ndarray) -> tuple[bool, bool]:
        """External block ``block``'s event update on y (in place): (ok, changed)."""

    def block_error(self, block: int) -> str:
        """The block's message after a failed update."""

    def block_quiet(self, block: int) -> bool:
        """True if the block's scheduled events are not logged (read after its update)."""


@dataclasses.dataclass
class EventLog:
    """The events of one chunk: time, event index, direction (+1/-1 for roots, 0 for scheduled)."""

    time: list = dataclasses.field(default_factory=list)
    index: list = dataclasses.field(default_factory=list)
    direction: list = dataclasses.field(default_factory=list)

    def add(self, counters: dict, t: float, ev: int, direction: int) -> None:
        self.time.append(t)
        self.index.append(ev)
        self.direction.append(direction)
        counters["n_events"] += 1


@dataclasses.dataclass
class EventState:
    """The driver's state that events change: the modes (mutated in place: the model reads this
    list), the counters of the run, the chatter rings and the next scheduled time event."""

    modes: list
    counters: dict
    rings: list
    ring_cap: int
    te_next: int = 0


@dataclasses.dataclass
class Outcome:
    """What handling the events at one time did: the state or a mode changed; a stop status (0: go on)."""

    changed: bool = False
    stop: int = 0


def new_state(pb, modes: list, counters: dict) -> EventState:
    """The event state at a (re)start: empty chatter rings, the first time event next."""
    cap = max(pb.chatter_max, pb.chatter_warn) + 1
    return EventState(modes=modes, counters=counters, rings=[[] for _ in range(pb.n_chatter)],
                      ring_cap=max(cap, 1))


# -- one event -------------------------------------------------------------------------------------

def mode_target(pb, action: int, modes: list) -> int | None:
    """The mode slot ``act_slot[action]`` goes to from its current mode; None if no transition of
    the action leaves it (a spurious root)."""
    slot = int(pb.act_slot[action])
    a, k = int(pb.act_trans_start[action]), int(pb.act_trans_count[action])
    return next((int(pb.trans_to[j]) for j in range(a, a + k) if pb.trans_from[j] == modes[slot]), None)


def chatter_count(ring: list, t: float, window: float, cap: int) -> int:
    """Record an event at t in its group's ring (the last ``cap`` times) and count those within
    ``window`` of t."""
    ring.append(t)
    if len(ring) > cap:
        del ring[0]
    return sum(1 for x in ring if t - x <= window)


def chatter_verdict(pb, counters: dict, slot: int, ev: int, t: float, count: int) -> bool:
    """The chatter guard on a group's count: note the first warning; True (and the message) to stop."""
    if pb.chatter_warn > 0 and count > pb.chatter_warn and counters["warn_event"] < 0:
        counters["warn_event"], counters["warn_time"] = ev, t
    if pb.chatter_max > 0 and count > pb.chatter_max:
        counters["message"] = (f"chattering: chatter group {slot} fired {count} times within "
                               f"{pb.chatter_window:g} s (event {ev}, t={t!r})")
        counters["fail_event"] = ev
        return True
    return False


def _block_action(pb, st: EventState, action: int, t: float, y, yp, actions: Actions) -> tuple[bool, int]:
    """(changed, stop) of the action's external-block update."""
    b = int(pb.act_block[action])
    ok, changed = actions.block_update(b, t, y, yp)
    if not ok:
        st.counters["fail_block"] = b
        st.counters["message"] = f"external block {b}: event update failed: {actions.block_error(b)}"
        return changed, BLOCK_FAILED
    return changed, 0


def apply_event(pb, st: EventState, ev: int, action: int, t: float, y: np.ndarray, yp: np.ndarray,
                actions: Actions) -> tuple[bool | None, int]:
    """Event ``ev`` with its ``action`` at t on y (in place): (changed, stop); changed is None for a
    spurious root (no transition from the current mode: nothing done, nothing logged)."""
    changed = False
    if pb.act_slot[action] >= 0:
        target = mode_target(pb, action, st.modes)
        if target is None:
            return None, 0
        st.modes[int(pb.act_slot[action])] = target
        changed = True
    if pb.act_reset[action] >= 0:
        actions.reset(int(pb.act_reset[action]), t, y, yp, st.modes)
        changed = True
    if pb.act_block[action] >= 0:
        bchanged, stop = _block_action(pb, st, action, t, y, yp, actions)
        if stop:
            return changed, stop
        changed = changed or bchanged
    if st.counters["n_events"] >= pb.max_events:
        st.counters["message"] = f"event log full (max_events={pb.max_events}) at t={t!r} (event {ev})"
        st.counters["fail_event"] = ev
        return changed, EVENT_LOG_FULL
    group = int(pb.chatter_groups[action])
    if group >= 0 and chatter_verdict(pb, st.counters, group, ev, t,
                                      chatter_count(st.rings[group], t, pb.chatter_window, st.ring_cap)):
        return changed, CHATTER
    return changed, 0


# -- the events at one time ------------------------------------------------------------------------

def initial_time_events(pb, st: EventState, y: np.ndarray, yp: np.ndarray, actions: Actions) -> None:
    """The time events at or before t0 act on the initial state (not logged, not counted)."""
    while st.te_next < len(pb.te_time) and pb.te_time[st.te_next] <= pb.t0:
        apply_event(pb, st, pb.n_root_events + st.te_next, int(pb.te_action[st.te_next]), pb.t0, y, yp, actions)
        st.te_next += 1


def handle_roots(pb, st: EventState, fired: list, t: float, y: np.ndarray, yp: np.ndarray,
                 actions: Actions, log: EventLog) -> Outcome:
    """The roots IDA found at t (``fired[i]``: the crossing's direction, 0 if event i did not fire),
    in event order, until one stops the run."""
    out = Outcome()
    for i, d in enumerate(fired):
        if d == 0:
            continue
        changed, out.stop = apply_event(pb, st, i, int(pb.ev_action[i]), t, y, yp, actions)
        if changed is None:
            st.counters["spurious_roots"] += 1
            continue
        if out.stop == EVENT_LOG_FULL:
            break
        out.changed = out.changed or changed
        log.add(st.counters, t, i, int(d))
        if out.stop:
            break
    return out


def _time_events(pb, st: EventState, t: float, y, yp, actions: Actions, log: EventLog) -> int:
    """The scheduled time events due at t; the stop status."""
    stop = 0
    while st.te_next < len(pb.te_time) and pb.te_time[st.te_next] <= t and not stop:
        ev = pb.n_root_events + st.te_next
        changed, stop = apply_event(pb, st, ev, int(pb.te_action[st.te_next]), t, y, yp, actions)
        st.te_next += 1
        st.counters["time_events"] += 1
        if changed is None:
            st.counters["spurious_roots"] += 1
            continue
        if stop == EVENT_LOG_FULL:
            break
        log.add(st.counters, t, ev, 0)
    return stop


def _block_times(pb, st: EventState, block_events: list, due: list, t_before: float, t: float, y, yp,
                 actions: Actions, log: EventLog) -> int:
    """The external blocks' scheduled events (each block's last event) due in (t_before, t]; the
    stop status."""
    stop = 0
    off = pb.n_root_events - sum(block_events)
    for b, (n_ev, tb) in enumerate(zip(block_events, due)):
        if stop:
            break
        if tb != math.inf and n_ev > 0 and t_before < tb <= t:
            ev = off + n_ev - 1
            changed, stop = apply_event(pb, st, ev, int(pb.ev_action[ev]), t, y, yp, actions)
            st.counters["time_events"] += 1
            if changed is not None and stop != EVENT_LOG_FULL and not actions.block_quiet(b):
                log.add(st.counters, t, ev, 0)
        off += n_ev
    return stop


def handle_stop_time(pb, st: EventState, block_events: list, due: list, t_before: float, t: float,
                     y: np.ndarray, yp: np.ndarray, actions: Actions, log: EventLog) -> Outcome:
    """IDA stopped at a scheduled time t: the time events, then the blocks' scheduled events. It is
    always a change (a restart: the forcing may have a kink there)."""
    stop = _time_events(pb, st, t, y, yp, actions, log)
    if not stop:
        stop = _block_times(pb, st, block_events, due, t_before, t, y, yp, actions, log)
    return Outcome(changed=True, stop=stop)


def handle_end_points(pb, st: EventState, block_events: list, due: list, t_before: float, t: float,
                      y: np.ndarray, yp: np.ndarray, actions: Actions, log: EventLog) -> Outcome | None:
    """IDA reached t_end: a sampled block's communication point there still acts (the last row shows
    the step that ends at t_end); no other scheduled event does. None when none is due."""
    quiet = [tb if actions.block_quiet(b) else math.inf for b, tb in enumerate(due)]
    if not any(t_before < tb <= t for tb in quiet):
        return None
    stop = _block_times(pb, st, block_events, quiet, t_before, t, y, yp, actions, log)
    return Outcome(changed=True, stop=stop)


# -- the step around them --------------------------------------------------------------------------

def stop_time(pb, te_next: int, due: list, t_before: float) -> float:
    """IDA's stop time for the next step from t_before: t_end, the next time event, or the first of
    the blocks' scheduled times (``due``) after t_before, whichever comes first."""
    tstop = pb.t_end
    if te_next < len(pb.te_time) and pb.te_time[te_next] < tstop:
        tstop = float(pb.te_time[te_next])
    for tb in due:
        if t_before < tb < tstop:
            tstop = tb
    return tstop


def at_stop_time(flag: int, t: float, tstop: float, t_end: float) -> bool:
    """True if IDA returned at a scheduled time (not t_end, which is only the last output)."""
    return flag == TSTOP_RETURN and t == tstop and tstop < t_end


def row_due(tout: float, t: float) -> bool:
    """After a stop at t: True if t is the output time tout (to round-off), so the row is stored now
    (IDA would refuse tout as too close to t, or return the same root again)."""
    gap = abs(tout - t)
    return gap == 0.0 or gap < 2.0 * np.finfo(float).eps * (abs(t) + abs(tout))


def recovery_due(flag: int, counters: dict, max_recoveries: int, t: float, t_recovered: float) -> bool:
    """A recovery restart follows a failed step (error test or corrector) if any is left and IDA got
    past the time of the last one."""
    return flag in (ERR_FAIL, CONV_FAIL) and counters["recoveries"] < max_recoveries and t > t_recovered


Reinit = Callable[[float, np.ndarray, np.ndarray], "tuple[np.ndarray, np.ndarray] | None"]


def recover(reinit: Reinit, failed: tuple, last: tuple, go_back: bool) -> tuple | None:
    """A recovery restart: a consistent re-initialisation at IDA's last step ``failed`` = (t, y, yp);
    where that finds none and ``go_back`` allows it, at the state IDA last returned, ``last``.
    Returns (t, y, yp) to go on from, or None (the original failure stands)."""
    t, y, yp = failed
    state = reinit(t, y, yp)
    if state is None and go_back and last[0] < t:
        t, y, yp = last
        state = reinit(t, y, yp)
    return None if state is None else (t, *state)


def count_recovery(counters: dict, t_failed: float) -> None:
    """Bookkeeping of a successful recovery restart (the first one's time is reported)."""
    if counters["recoveries"] == 0:
        counters["recovery_time"] = t_failed
    counters["recoveries"] += 1
