"""A conduction chain written two ways, for the element-kernel tests and benchmark.

N nodes of heat capacity C at temperatures T_k, linked in a line by conductances G; node 0 is
heated with power Q. Each node's row is C T_k' - sum over its links G (T_j - T_k) - Q_k = 0.
Energy is conserved: sum_k C (T_k(t) - T_k(0)) = Q t exactly.

``ChainElements`` writes one node and one link as element kernels (the generated code does
not depend on N); ``ChainScalar`` writes every row as a scalar expression.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cosim.core.component import Component, ElementKernel, ElementSet, Equations, Row, Var, param


@dataclass(frozen=True, kw_only=True)
class ChainParams:
    count: int = param(10, unit="1", doc="number of nodes", positive=True)
    capacity: float = param(2.0, unit="J/K", doc="heat capacity of a node", positive=True)
    conductance: float = param(0.5, unit="W/K", doc="conductance of a link", positive=True)
    power: float = param(3.0, unit="W", doc="heating power into node 0", nonnegative=True)
    initial: float = param(300.0, unit="K", doc="initial temperature", positive=True)


class _Chain(Component):
    Params = ChainParams

    @cached_property
    def states(self):
        return tuple(Var(f"T[{k}]", "K", f"temperature of node {k}", 300.0) for k in range(int(self.params.count)))

    def initial(self):
        return {v.name: self.params.initial for v in self.states}


NODE = ElementKernel("node", ("T",), ("capacity", "power"), 1,
                     lambda e: [e.q[0] * e.dx[0] - e.q[1]])
LINK = ElementKernel("link", ("T_a", "T_b"), ("conductance",), 2,
                     lambda e: [-e.q[0] * (e.x[1] - e.x[0]), e.q[0] * (e.x[1] - e.x[0])])


class ChainElements(_Chain):
    type_name = "chain_elements"

    def equations(self, s):
        return Equations(rows=[Row(0.0, 1.0) for _ in self.states])

    def elements(self):
        p, n = self.params, int(self.params.count)
        nodes = ElementSet(NODE, np.arange(n).reshape(n, 1), np.arange(n).reshape(n, 1),
                           np.column_stack([np.full(n, p.capacity), np.r_[p.power, np.zeros(n - 1)]]))
        a = np.arange(n - 1)
        links = ElementSet(LINK, np.column_stack([a, a + 1]), np.column_stack([a, a + 1]),
                           np.full((n - 1, 1), p.conductance))
        return [nodes, links]


class ChainScalar(_Chain):
    type_name = "chain_scalar"

    def equations(self, s):
        n = int(self.params.count)
        T = [s.x[f"T[{k}]"] for k in range(n)]
        dT = [s.dx[f"T[{k}]"] for k in range(n)]
        C, G, Q = s.p.capacity, s.p.conductance, s.p.power
        rows = []
        for k in range(n):
            r = C * dT[k] - (Q if k == 0 else 0.0)
            # the same operations in the same order as the kernels: node, then link k-1, link k
            if k > 0:
                r = r + G * (T[k] - T[k - 1])
            if k < n - 1:
                r = r + (-(G * (T[k + 1] - T[k])))
            rows.append(Row(r, 1.0))
        return Equations(rows=rows)
