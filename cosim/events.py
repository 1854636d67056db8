"""Hybrid behaviour at roots: mode transitions, the event log and the chatter (Zeno) guard.

When IDA reports roots, the fired events are taken in index order. A logging-only event is
recorded. An event with transitions switches its component's mode if one of its transitions
starts from the current mode; a root that would not change the mode is ignored and counted
as spurious (a re-crossing right after a switch). If any mode changed, the caller
re-initialises IDA. More than ``chatter_warn`` mode changes of one component within
``chatter_window`` seconds record a warning; more than ``chatter_max`` stop the run with an
error naming the component and the time. The compiled driver implements the same rules in
C (``cosim/native/ida_driver.c``); the backend-agreement tests hold them equal.
"""

from __future__ import annotations

from collections import deque

import numpy as np

STATUS_CHATTER = 1
STATUS_LOG_FULL = 2


class EventBook:
    def __init__(self, system, settings, modes: list[int]):
        self.events = system.events
        self.modes = modes
        self.settings = settings
        self.time: list[float] = []
        self.index: list[int] = []
        self.direction: list[int] = []
        self.spurious = 0
        self.warn_event, self.warn_time = -1, None
        self.fail_event = -1
        self.message = ""
        self._recent = [deque(maxlen=settings.chatter_max + 1) for _ in modes]

    def _log(self, t: float, i: int, d: int) -> bool:
        if len(self.time) >= self.settings.max_events:
            self.message = (f"the event log is full ({self.settings.max_events} events); raise "
                            f"solver.max_events or shorten the run")
            self.fail_event = i
            return False
        self.time.append(t)
        self.index.append(i)
        self.direction.append(d)
        return True

    def handle(self, t: float, rootinfo) -> tuple[bool, int]:
        """Apply the fired events; returns (mode changed, stop status or 0)."""
        changed = False
        for i, d in enumerate(np.asarray(rootinfo).tolist()):
            if d == 0:
                continue
            ev = self.events[i]
            if ev.mode_slot < 0:
                if not self._log(t, i, d):
                    return changed, STATUS_LOG_FULL
                continue
            slot = ev.mode_slot
            target = next((to for frm, to in ev.transitions if frm == self.modes[slot]), None)
            if target is None:
                self.spurious += 1
                continue
            self.modes[slot] = int(target)
            changed = True
            if not self._log(t, i, d):
                return changed, STATUS_LOG_FULL
            status = self._chatter(t, i, slot)
            if status:
                return changed, status
        return changed, 0

    def _chatter(self, t: float, i: int, slot: int) -> int:
        recent = self._recent[slot]
        recent.append(t)
        s = self.settings
        if len(recent) > s.chatter_max and t - recent[0] <= s.chatter_window:
            self.fail_event = i
            self.message = (f"chatter: more than {s.chatter_max} mode changes within "
                            f"{s.chatter_window:g} s (a Zeno-like cascade of events)")
            return STATUS_CHATTER
        if self.warn_event < 0 and s.chatter_warn > 0 and len(recent) > s.chatter_warn and \
                t - recent[-(s.chatter_warn + 1)] <= s.chatter_window:
            self.warn_event, self.warn_time = i, t
        return 0

    def arrays(self) -> dict:
        return {"event_time": np.array(self.time, dtype=float),
                "event_index": np.array(self.index, dtype=np.int32),
                "event_direction": np.array(self.direction, dtype=np.int32)}

    def stats(self) -> dict:
        return {"n_events": len(self.time), "spurious_roots": self.spurious,
                "warn_event": self.warn_event, "warn_time": self.warn_time,
                "fail_event": self.fail_event}
