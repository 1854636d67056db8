"""One wall-clock limit for a whole command: loading, the body's tables and statics, the assembly, the
compilation and the solve.

``with wall_limit(seconds):`` makes a :class:`Deadline` the current one for the code it runs (a context
variable, so the stages need no extra argument threaded through the component and registry protocols);
the long loops of each stage call :func:`check` with the name of the stage, which raises
:class:`cosim.core.errors.WallTimeExceeded` once the limit has passed, and a subprocess takes
:func:`timeout` as its own. A nested limit never extends an outer one: the earlier end wins.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import time

from cosim.core.errors import WallTimeExceeded


@dataclasses.dataclass(frozen=True)
class Deadline:
    """``seconds`` of wall-clock time from ``start`` (``time.perf_counter()``)."""

    seconds: float
    start: float

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def remaining(self) -> float:
        return self.seconds - self.elapsed()

    def expired(self) -> bool:
        return self.elapsed() > self.seconds

    def check(self, stage: str) -> None:
        """Raise WallTimeExceeded naming ``stage`` (what was being done: "computing the body's table")."""
        elapsed = self.elapsed()
        if elapsed > self.seconds:
            raise WallTimeExceeded(stage, elapsed, self.seconds)


_CURRENT: contextvars.ContextVar[Deadline | None] = contextvars.ContextVar("cosim_deadline", default=None)


def current() -> Deadline | None:
    """The deadline in force, or None (no limit)."""
    return _CURRENT.get()


@contextlib.contextmanager
def wall_limit(seconds: float | None):
    """Run the body under a limit of ``seconds`` from now (None: the outer limit, if any, stays)."""
    outer = _CURRENT.get()
    limit = outer
    if seconds is not None:
        limit = Deadline(float(seconds), time.perf_counter())
        if outer is not None and outer.remaining() <= limit.remaining():
            limit = outer
    token = _CURRENT.set(limit)
    try:
        yield limit
    finally:
        _CURRENT.reset(token)


def check(stage: str) -> None:
    """Raise WallTimeExceeded if the current deadline has passed (nothing if there is none)."""
    limit = _CURRENT.get()
    if limit is not None:
        limit.check(stage)


def timeout(default: float) -> float:
    """A subprocess's timeout: ``default`` seconds, or less if the current deadline ends sooner
    (at least a millisecond, so that an expired deadline times the subprocess out at once)."""
    limit = _CURRENT.get()
    return default if limit is None else max(1e-3, min(default, limit.remaining()))
