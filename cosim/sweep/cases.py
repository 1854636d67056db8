"""The cases of a sweep: its axes (grid dimensions, Monte Carlo draws), the cases crossed from them,
each with its merged scene, its hash (the key of its results) and its group (cases that share one
assembled model and differ only in parameters rebound per case)."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
from dataclasses import dataclass

import numpy as np

from cosim.core.version import __version__

__all__ = ["Axis", "Dim", "Draw", "Case", "draw_samples", "generate", "case_hash", "digest"]


@dataclass(frozen=True)
class Axis:
    """One swept key: its SI unit (or "" for a non-numeric value), kind and values (SI)."""

    key: str
    name: str
    unit: str
    kind: str            # "number" | "int" | "choice" | "bool" | "list" | "other"
    values: tuple
    bindable: bool       # a numeric component parameter: rebound without re-assembly


@dataclass(frozen=True)
class Dim:
    name: str
    axes: tuple[Axis, ...]

    @property
    def size(self) -> int:
        return len(self.axes[0].values)


@dataclass(frozen=True)
class Draw:
    axis: Axis
    distribution: str
    parameters: dict      # SI


@dataclass(frozen=True)
class Case:
    index: tuple[int, ...]      # position along the dims (then the sample)
    scene: dict                 # merged scene, quantities in SI
    hash: str
    group: str                  # cases of one group share the assembled model
    bind: tuple[str, ...]       # "component.field" rebound per case
    coords: dict                # coordinate name -> value


def draw_samples(specs, samples: int, seed: int) -> list[Draw]:
    """The Monte Carlo values of each (axis, distribution, parameters), in order, from one generator
    seeded with ``seed``: the same file gives the same samples."""
    rng = np.random.default_rng(seed)
    draws = []
    for axis, dist, q in specs:
        if dist == "normal":
            x = rng.normal(q["mean"], q["std"], samples)
        elif dist == "uniform":
            x = rng.uniform(q["low"], q["high"], samples)
        else:
            x = q["median"] * np.exp(rng.normal(0.0, q["sigma"], samples))
        draws.append(Draw(dataclasses.replace(axis, values=tuple(float(v) for v in x)), dist, q))
    return draws


def _set(data: dict, key: str, value) -> None:
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        child = node.get(part)
        child = dict(child) if isinstance(child, dict) else {}
        node[part] = child
        node = child
    node[parts[-1]] = value


def digest(obj) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def case_hash(scene: dict) -> str:
    """The key of a case's results: its merged scene (SI) and the package version."""
    return digest({"scene": scene, "cosim": __version__})


def generate(sw) -> list[Case]:
    """Every case of the sweep (a :class:`cosim.sweep.spec.Sweep`): the grid crossed with the samples."""
    axes_of = [d.axes for d in sw.dims]
    sample_range = range(sw.samples) if sw.draws else [None]
    bind = tuple(sorted({a.key for d in sw.dims for a in d.axes if a.bindable}
                        | {d.axis.key for d in sw.draws if d.axis.bindable}))
    out = []
    for index in itertools.product(*[range(d.size) for d in sw.dims], sample_range):
        grid_index, sample = index[:-1], index[-1]
        scene = _shallow(sw.base)
        coords = {}
        for axes, k in zip(axes_of, grid_index):
            for a in axes:
                _set(scene, a.key, copy.deepcopy(a.values[k]))
                coords[a.name] = a.values[k]
        if sample is not None:
            coords["sample"] = sample
            for d in sw.draws:
                _set(scene, d.axis.key, d.axis.values[sample])
                coords[d.axis.name] = d.axis.values[sample]
        structure = _shallow(scene)
        for section in ("solver", "experiment", "meta"):
            structure.pop(section, None)
        for key in bind:
            _set(structure, key, None)
        out.append(Case(tuple(i for i in index if i is not None), scene, case_hash(scene), digest(structure),
                        tuple(k.split(".", 1)[1].replace(".params.", ".") for k in bind), coords))
    return out


def _shallow(data: dict) -> dict:
    return {k: _shallow(v) if isinstance(v, dict) else v for k, v in data.items()}
