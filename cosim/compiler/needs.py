"""What a scene needs: the components whose variables something reads, the rest skipped.

A component is needed if one of its variables or modes is recorded (a name or glob of the
record list), if it has events (the event log is part of what a run produces), if one of its
variables is read from outside (an exported FMU's outputs), or if a needed component reads one
of its variables through a connection. :func:`select` keeps those, in scene order, and says
of every other one why it was skipped. The record ``("*",)`` (the default) needs everything.

Skipping removes unknowns from the DAE, so the solver's error norm runs over fewer of them: the
kept variables' values then agree with the full scene's to the tolerance, not bit for bit.
"""

from __future__ import annotations

import difflib
import fnmatch
import re
from dataclasses import dataclass

from cosim.core.component import Component
from cosim.core.errors import SceneError

_ARRAY_NAME = re.compile(r"^(.*)\[(\d+)\]$")


@dataclass(frozen=True)
class Selection:
    """The components and connections a scene needs, and the skipped components with the reason."""

    components: list
    connections: list
    skipped: tuple[tuple[str, str], ...]      # (component, why it was skipped), in scene order
    read_by_skipped: frozenset[str]            # kept variables whose only readers were skipped


def variable_names(c: Component) -> list[str]:
    """The names a record list can match for ``c``: its states, algebraics, outputs (an array
    variable ``x[k]`` also as ``x``) and mode slots, as ``component.name``."""
    names = []
    for v in (*c.states, *c.algebraics, *c.outputs):
        names.append(f"{c.name}.{v.name}")
        m = _ARRAY_NAME.match(v.name)
        if m:
            names.append(f"{c.name}.{m.group(1)}")
    names += [f"{c.name}.{slot}" for slot, _ in c.mode_slots]
    return names


def select(components: list[Component], connections: list, record=("*",), exposed=frozenset()) -> Selection:
    """The components ``record`` (names or globs), events, ``exposed`` variables and connections need."""
    patterns = tuple(record)
    _check_patterns(components, patterns)
    needed = _closure(_roots(components, patterns, exposed), _readers(components, connections))
    if len(needed) == len(components):
        return Selection(list(components), list(connections), (), frozenset())
    kept = [c for c in components if c.name in needed]
    kept_cons = [con for con in connections if con.target.split(".", 1)[0] in needed]
    dropped = [con for con in connections if con.target.split(".", 1)[0] not in needed]
    skipped = tuple((c.name, _reason(c.name, dropped, patterns)) for c in components if c.name not in needed)
    return Selection(kept, kept_cons, skipped, frozenset(con.source for con in dropped))


def _check_patterns(components, patterns: tuple) -> None:
    """A record entry that names nothing would silently skip what it meant to keep: refuse it."""
    names = [n for c in components for n in variable_names(c)]
    unmatched = [p for p in patterns if not any(fnmatch.fnmatchcase(n, p) for n in names)]
    if unmatched:
        close = difflib.get_close_matches(unmatched[0], names, n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise SceneError([("experiment.record", f"{', '.join(map(repr, unmatched))} matches no variable of the "
                           f"scene (expected 'component.variable' names or globs such as \"valve.*\"){hint}")])


def _roots(components, patterns: tuple, exposed) -> list[str]:
    """Components with a recorded variable, an event or a variable read from outside."""
    exposed_of = {name.split(".", 1)[0] for name in exposed}

    def recorded(c):
        return any(fnmatch.fnmatchcase(n, p) for n in variable_names(c) for p in patterns)

    return [c.name for c in components if c.events or c.time_events() or c.name in exposed_of or recorded(c)]


def _readers(components, connections) -> dict[str, set[str]]:
    """Component -> the components whose variables it reads."""
    names = {c.name for c in components}
    reads: dict[str, set[str]] = {}
    for con in connections:
        src, dst = con.source.split(".", 1)[0], con.target.split(".", 1)[0]
        if src in names and dst in names and src != dst:
            reads.setdefault(dst, set()).add(src)
    return reads


def _closure(roots: list[str], reads: dict[str, set[str]]) -> set[str]:
    needed, stack = set(roots), list(roots)
    while stack:
        for src in reads.get(stack.pop(), ()):
            if src not in needed:
                needed.add(src)
                stack.append(src)
    return needed


def _reason(name: str, dropped: list, patterns: tuple) -> str:
    fed = sorted({con.target.split(".", 1)[0] for con in dropped if con.source.split(".", 1)[0] == name})
    reads = f"only skipped components read it ({', '.join(fed)})" if fed else "nothing reads its variables"
    return (f"no recorded variable, no event and {reads}; record = {list(patterns)}: "
            f"add \"{name}.*\" to it to keep it")
