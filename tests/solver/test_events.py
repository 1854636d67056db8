"""The event rules (cosim.solver.events) on plain data: no solver, a hand-made event table."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from cosim.solver import events
from cosim.solver.abi import BLOCK_FAILED, CHATTER, EVENT_LOG_FULL


def table(**over):
    """Two root events on mode slot 0 (0 -> 1, 1 -> 0), a time event at 0.5 that resets the state
    (action 2) and one at 0.7 whose block fails (action 3)."""
    pb = dict(act_slot=[0, 0, -1, -1], act_trans_start=[0, 1, 0, 0], act_trans_count=[1, 1, 0, 0],
              trans_from=[0, 1], trans_to=[1, 0], act_reset=[-1, -1, 0, -1], act_block=[-1, -1, -1, 0],
              chatter_groups=[0, 0, -1, -1], n_chatter=1, chatter_window=1.0, chatter_warn=0, chatter_max=0,
              max_events=100, ev_action=[0, 1], n_root_events=2, te_time=[0.5, 0.7], te_action=[2, 3],
              t0=0.0, t_end=1.0)
    pb.update(over)
    return SimpleNamespace(**{k: np.asarray(v) if isinstance(v, list) else v for k, v in pb.items()})


class Model:
    """Actions that record what they were asked to do."""

    def __init__(self, block_ok=True):
        self.calls, self.block_ok = [], block_ok

    def reset(self, index, t, y, yp, modes):
        self.calls.append(("reset", index, t))
        y[0] = 0.0

    def block_update(self, block, t, y, yp):
        self.calls.append(("block", block, t))
        return self.block_ok, False

    def block_error(self, block):
        return "broken"

    def block_quiet(self, block):
        return False


def state(pb, modes=(0,)):
    counters = dict(n_events=0, spurious_roots=0, time_events=0, recoveries=0, warn_event=-1, warn_time=math.nan,
                    fail_event=-1, fail_block=-1, message="", recovery_time=math.nan)
    return events.new_state(pb, list(modes), counters)


def test_a_root_switches_the_mode_and_a_spurious_one_is_counted_only():
    pb, log, y = table(), events.EventLog(), np.array([1.0])
    st = state(pb)
    out = events.handle_roots(pb, st, [1, -1], 0.25, y, y, Model(), log)
    # event 0 switches 0 -> 1; event 1 (1 -> 0) then finds mode 1 and switches back: both logged
    assert (out.changed, out.stop, st.modes, log.index, log.direction) == (True, 0, [0], [0, 1], [1, -1])
    out = events.handle_roots(pb, st, [0, 1], 0.3, y, y, Model(), log)
    assert (out.changed, st.counters["spurious_roots"], len(log.time)) == (False, 1, 2)


def test_a_stop_time_applies_the_time_events_due_and_is_always_a_change():
    pb, log, y, model = table(), events.EventLog(), np.array([1.0]), Model()
    st = state(pb)
    assert events.stop_time(pb, st.te_next, [], 0.0) == 0.5
    assert events.stop_time(pb, st.te_next, [0.4, math.inf], 0.0) == 0.4     # a block's scheduled time first
    assert events.at_stop_time(events.TSTOP_RETURN, 0.5, 0.5, pb.t_end)
    assert not events.at_stop_time(events.TSTOP_RETURN, 1.0, 1.0, pb.t_end)  # t_end is only the last output
    out = events.handle_stop_time(pb, st, [], [], 0.0, 0.5, y, y, model, log)
    assert (out.changed, out.stop, y[0], st.te_next, log.direction) == (True, 0, 0.0, 1, [0])
    assert model.calls == [("reset", 0, 0.5)] and st.counters["time_events"] == 1


def test_a_failed_block_update_stops_with_its_message():
    pb, log, y = table(), events.EventLog(), np.array([1.0])
    st = state(pb)
    st.te_next = 1
    out = events.handle_stop_time(pb, st, [], [], 0.5, 0.7, y, y, Model(block_ok=False), log)
    assert out.stop == BLOCK_FAILED and st.counters["fail_block"] == 0 and "broken" in st.counters["message"]


def test_the_event_log_capacity_and_the_chatter_guard_stop_the_run():
    pb, y = table(max_events=1), np.array([1.0])
    st = state(pb)
    st.counters["n_events"] = 1
    assert events.apply_event(pb, st, 0, 0, 0.1, y, y, Model()) == (True, EVENT_LOG_FULL)
    pb = table(chatter_warn=2, chatter_max=3)
    st = state(pb)
    stops = [events.apply_event(pb, st, 0, k % 2, 0.1 * k, y, y, Model())[1] for k in range(4)]
    assert stops == [0, 0, 0, CHATTER] and st.counters["warn_event"] == 0 and st.counters["fail_event"] == 0
    assert events.chatter_count([0.0, 0.1], 2.0, window=1.0, cap=2) == 1    # ring of 2: 0.1 and 2.0 kept


def test_a_recovery_goes_back_to_the_last_state_only_when_the_failed_step_has_none():
    tried = []

    def reinit(t, y, yp):
        tried.append(t)
        return None if t == 2.0 else (y + 1, yp)

    one = np.zeros(1)
    assert events.recover(reinit, (2.0, one, one), (1.5, one, one), go_back=True)[0] == 1.5
    assert events.recover(reinit, (2.0, one, one), (1.5, one, one), go_back=False) is None
    assert tried == [2.0, 1.5, 2.0]
    counters = dict(recoveries=0, recovery_time=math.nan)
    assert events.recovery_due(events.CONV_FAIL, counters, 1, 2.0, 1.0)
    assert not events.recovery_due(events.CONV_FAIL, counters, 1, 1.0, 1.0)       # no progress since the last
    events.count_recovery(counters, 2.0)
    assert counters == dict(recoveries=1, recovery_time=2.0)
    assert not events.recovery_due(events.ERR_FAIL, counters, 1, 3.0, 2.0)       # none left


def test_a_row_is_due_at_the_output_time_to_round_off():
    assert events.row_due(1.0, 1.0) and events.row_due(0.3, 0.1 + 0.2) and not events.row_due(0.3, 0.29)
