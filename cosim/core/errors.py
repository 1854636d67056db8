"""The errors cosim raises to users: every one says where (key or component), what and when."""

from __future__ import annotations


class CosimError(Exception):
    """Base of cosim's user-facing errors (the CLI prints them without a traceback)."""


class SceneError(CosimError):
    """One or more problems in a scene, each as (key, message); all are reported at once."""

    def __init__(self, problems: list[tuple[str, str]]):
        self.problems = list(problems)
        lines = [f"{key}: {msg}" for key, msg in self.problems]
        super().__init__(f"{len(lines)} problem{'s' if len(lines) != 1 else ''} in the scene:\n  "
                         + "\n  ".join(lines))


class SolverError(CosimError):
    """The integration failed or was stopped; names the component, the time and the reason.

    ``partial`` holds the results computed up to the failure (a RunResult), if any.
    """

    def __init__(self, message: str, *, component: str | None = None, time: float | None = None,
                 partial=None):
        self.component = component
        self.time = time
        self.partial = partial
        where = []
        if component:
            where.append(f"in component '{component}'")
        if time is not None:
            where.append(f"at t = {time:.9g} s")
        super().__init__(f"solver stopped {' '.join(where)}: {message}" if where else message)


class Interrupted(CosimError):
    """The run was interrupted (Ctrl-C, SIGTERM) or hit its wall-clock limit; ``partial`` holds the
    results computed so far (in memory, or the attributes of the ``OUT.partial.nc`` file kept)."""

    def __init__(self, message: str, *, time: float | None = None, partial=None, by_signal: bool = True):
        self.time = time
        self.partial = partial
        self.by_signal = by_signal   # False: the wall-clock limit
        super().__init__(message if time is None else f"{message} at t = {time:.9g} s")


class WallTimeExceeded(Interrupted):
    """The wall-clock limit (``--max-wall``, ``cosim.run(max_wall=...)``) passed before the solve began:
    while loading, computing the body's table or statics, assembling or compiling. Names the stage and
    the time spent; nothing was solved, so there are no partial results."""

    def __init__(self, stage: str, elapsed: float, limit: float):
        self.stage = stage
        self.elapsed = elapsed
        self.limit = limit
        super().__init__(f"wall-clock limit of {limit:g} s reached while {stage} (after {elapsed:.1f} s; "
                         f"nothing was solved)", by_signal=False)
