"""Thread safety: the interned expression graph (cosim/core/expr.py) and whole assemblies built from
several threads at once give exactly what one thread gives.

Python switches threads every 5 ms by default, so a race in a few microseconds of code is rare;
the tests shorten the switch interval to a microsecond, which makes the interleavings that broke
interning (two threads missing the same key and each inserting its own node) happen in every run.
"""

from __future__ import annotations

import gc
import random
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

import pytest

import cosim.compiler.assembly
import cosim.io.scene
from cosim.core import expr as E

THREADS = 8


@pytest.fixture(autouse=True)
def frequent_thread_switches():
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        yield
    finally:
        sys.setswitchinterval(old)


def run_together(fn, n: int = THREADS) -> list:
    """``fn(k)`` for k in range(n), each in its own thread, all released at the same moment."""
    start = threading.Barrier(n)

    def task(k):
        start.wait()
        return fn(k)

    with ThreadPoolExecutor(n) as pool:
        return list(pool.map(task, range(n)))


def _signature(root: E.Expr):
    """A structural fingerprint built without interning: (op, payload, child positions) in walk order."""
    nodes = E.walk([root])
    index = {id(n): k for k, n in enumerate(nodes)}
    return tuple((n.op, n.payload, tuple(index[id(a)] for a in n.args)) for n in nodes)


# -- whole assemblies --------------------------------------------------------------------------

def jacobian_entries(system):
    """The Jacobian entry list, comparable across systems: each entry's plain fields (row,
    column or pattern slot) as they are, its expression as a structural signature."""
    return [tuple(_signature(x) if isinstance(x, E.Expr) else x for x in entry)
            for entry in system.functions.jacobian]


def _entry_nodes(system):
    return [x for entry in system.functions.jacobian for x in entry if isinstance(x, E.Expr)]


@pytest.fixture(scope="module")
def serial():
    sc = cosim.io.scene.load(cosim.io.scene.bundled("oscillator"))
    system = cosim.compiler.assembly.assemble(sc.components, sc.connections)
    assert system.functions.jacobian, "the default scene has Jacobian entries"
    return sc, system, system.c_source, jacobian_entries(system)


def _assert_same_system(system, serial_system, c_source, jac):
    assert system.c_source == c_source
    assert jacobian_entries(system) == jac
    assert (system.sparsity() == serial_system.sparsity()).all()
    # structurally equal means identical: every entry is the serial system's node
    assert all(a is b for a, b in zip(_entry_nodes(system), _entry_nodes(serial_system), strict=True))


@pytest.mark.parametrize("round_", range(6))
def test_concurrent_assemblies_of_one_scene_equal_the_serial_one(serial, round_):
    sc, system0, c_source, jac = serial
    systems = run_together(lambda k: cosim.compiler.assembly.assemble(sc.components, sc.connections))
    for system in systems:
        _assert_same_system(system, system0, c_source, jac)


@pytest.mark.parametrize("round_", range(4))
def test_concurrent_loads_and_assemblies_equal_the_serial_one(serial, round_):
    _, system0, c_source, jac = serial

    def load_and_assemble(k):
        sc = cosim.io.scene.load(cosim.io.scene.bundled("oscillator"))
        return cosim.compiler.assembly.assemble(sc.components, sc.connections)

    for system in run_together(load_and_assemble):
        _assert_same_system(system, system0, c_source, jac)


@pytest.mark.slow
def test_concurrent_assemblies_without_a_serial_system_alive_agree():
    # nothing keeps the nodes alive between rounds: the threads race to create every node afresh
    sc = cosim.io.scene.load(cosim.io.scene.bundled("oscillator"))
    for _ in range(3):
        gc.collect()
        systems = run_together(lambda k: cosim.compiler.assembly.assemble(sc.components, sc.connections))
        first = systems[0]
        for system in systems[1:]:
            _assert_same_system(system, first, first.c_source, jacobian_entries(first))
        del systems, first, system


# -- interning alone ---------------------------------------------------------------------------

def _random_expression(rng: random.Random, size: int) -> E.Expr:
    """A random graph over a few leaves (reproducible from the generator's state)."""
    leaves = [E.symbol("y", 0), E.symbol("y", 1), E.symbol("p", 0), E.symbol("yp", 2)]
    pool = list(leaves)
    for _ in range(size):
        a, b = rng.choice(pool), rng.choice(pool)
        c = rng.choice((0.5, 2.0, 3.0, -1.5))
        kind = rng.randrange(8)
        if kind == 0:
            node = a + b
        elif kind == 1:
            node = a * b - c
        elif kind == 2:
            node = E.tanh(a) / (b * b + c * c)
        elif kind == 3:
            node = E.where(a > c, b, a * c)
        elif kind == 4:
            node = E.sqrt(E.fabs(a) + c)
        elif kind == 5:
            node = a ** c + E.exp(-b)
        elif kind == 6:
            node = E.maximum(a, b + c)
        else:
            node = E.logical_and(a < b, b > c)
            node = E.where(node, a, b)
        pool.append(node)
    return pool[-1] + pool[len(pool) // 2]


def _assert_interned(nodes):
    """Structural equality implies identity, over every node reachable from ``nodes``."""
    by_structure: dict = {}
    for node in E.walk(nodes):
        key = (node.op, node.payload, tuple(id(a) for a in node.args))
        other = by_structure.setdefault(key, node)
        assert other is node, f"two distinct nodes for {node!r}"


@pytest.mark.slow
def test_threads_building_the_same_expressions_get_the_same_nodes():
    for round_ in range(8):
        results = run_together(lambda k: [_random_expression(random.Random(seed), 300)
                                          for seed in range(round_, round_ + 4)])
        for built in results[1:]:
            assert all(a is b for a, b in zip(built, results[0]))
        _assert_interned([e for built in results for e in built])
        del results, built
        gc.collect()


@pytest.mark.slow
def test_threads_building_different_and_shared_expressions_with_collections_in_between():
    # each thread builds one expression of its own and one shared by all, drops them, collects
    # garbage (nodes die, their ids are reused by the next ones) and builds again
    signatures = {}
    lock = threading.Lock()

    def work(k):
        out = []
        for step in range(6):
            if step and step % 2 == 0:   # drop the last two steps' nodes: they die, ids get reused
                own = shared = None
                out.clear()
                gc.collect()
            own = _random_expression(random.Random(1000 * k + step), 120)
            shared = _random_expression(random.Random(step % 2), 120)
            sig_own, sig_shared = _signature(own), _signature(shared)
            with lock:
                assert signatures.setdefault(("own", k, step), sig_own) == sig_own
                assert signatures.setdefault(("shared", step % 2), sig_shared) == sig_shared
            assert _random_expression(random.Random(step % 2), 120) is shared
            out += [own, shared]
        return out

    for _ in range(2):
        results = run_together(work)
        alive = [e for built in results for e in built]
        _assert_interned(alive)
        for built in results:        # the shared expressions of the last steps are every thread's
            assert built[1] is results[0][1] and built[3] is results[0][3]
        del results, alive
        gc.collect()


def test_threads_differentiating_one_graph_agree():
    # the derivative's nodes do not exist yet: the threads race to create them
    f = _random_expression(random.Random(7), 400)
    for var in (E.symbol("y", 0), E.symbol("y", 1), E.symbol("p", 0), E.symbol("yp", 2)):
        gc.collect()
        results = run_together(lambda k: E.derivative(f, var))
        assert all(d is results[0] for d in results)
        assert E.derivative(f, var) is results[0]
        _assert_interned(results)
        del results
