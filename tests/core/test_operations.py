"""The one table of expression operations (cosim.core.operations) and its readers: the C and Python
code generation, the NumPy emitter of the statics, expr.evaluate and expr.to_text."""

import builtins
import math
import string
import subprocess
import sys

import numpy as np
import pytest

from cosim.compiler import codegen
from cosim.core import expr as E
from cosim.core.operations import OPERATIONS, PRODUCT_POWERS, ieee, pow_number
from cosim.robot.statics import numpy_function

DIALECTS = ("c", "python", "numpy", "text")


def _placeholders(template: str) -> set[int]:
    return {int(name) for _, name, _, _ in string.Formatter().parse(template) if name is not None}


def _node(name: str):
    """A node of operation ``name`` over symbols a, b (conditions for the logic operations)."""
    a, b = E.symbol("a", None), E.symbol("b", None)
    if name == "where":
        return E.Expr("where", (a > b, a, b))
    if name in ("and", "or"):
        return E.Expr(name, (a > b, a < 1.0))
    if name == "not":
        return E.Expr("not", (a > b,))
    return E.Expr(name, (a, b)[:OPERATIONS[name].arity])


def test_every_spelling_takes_exactly_its_operands():
    for op in OPERATIONS.values():
        for dialect in DIALECTS:
            template = op.spelling(dialect)
            if template is None:    # written as statements by that dialect
                assert op.name == "where" and dialect in ("c", "python")
                continue
            assert _placeholders(template) == set(range(op.arity)), (op.name, dialect)


def test_python_spellings_name_what_the_generated_prelude_defines():
    namespace: dict = {}
    exec(codegen._PY_PRELUDE, namespace)
    for op in OPERATIONS.values():
        template = op.python
        if template is None or not template[0].isalpha():
            continue
        function = template.split("(", 1)[0]
        assert function in namespace or hasattr(builtins, function), op.name


def test_numpy_spellings_name_numpy_functions():
    for op in OPERATIONS.values():
        if op.numpy.startswith("np."):
            assert callable(getattr(np, op.numpy[3:].split("(", 1)[0])), op.name


def test_every_operation_of_expr_is_in_the_table():
    kinds = {name for name in (*E._UNARY, *E._BINARY, *E._COMPARE)} | {"and", "or", "not", "where"}
    assert kinds == set(OPERATIONS)


@pytest.mark.parametrize("name", sorted(OPERATIONS))
def test_to_text_and_the_emitters_spell_each_operation_from_the_table(name):
    node = _node(name)
    assert E.to_text(node) == OPERATIONS[name].text.format(*[E.to_text(a) for a in node.args])
    # the NumPy emitter writes one line per operation, spelled as the table says
    f = numpy_function([E.where(E.Expr("gt", (node, E.number(0.5))), 1.0, 0.0) if node.is_condition else node],
                       [E.symbol("a", None), E.symbol("b", None)])
    values = f(np.array([0.3, 2.0]), np.array([0.7, 1.5]))[0]
    for k, (a, b) in enumerate([(0.3, 0.7), (2.0, 1.5)]):
        expected = E.evaluate(node, {("a", None): a, ("b", None): b}, ieee=True)
        if node.is_condition:
            expected = 1.0 if expected > 0.5 else 0.0
        assert values[k] == expected or (math.isnan(values[k]) and math.isnan(expected))


def test_the_value_of_each_operation_is_the_table_s():
    a, b = 0.3, 0.7
    for name, op in OPERATIONS.items():
        if op.value is None or op.kind == "logic":
            continue
        node = _node(name)
        got = E.evaluate(node, {("a", None): a, ("b", None): b})
        assert got == op.value(*(a, b)[:op.arity]), name


def test_constant_small_powers_are_products_in_every_dialect_and_in_evaluate():
    x = E.symbol("y", 0)
    for exponent, template in PRODUCT_POWERS.items():
        fns = codegen.ModelFunctions(n=1, n_params=0, n_modes=0, residuals=(x ** exponent,), jacobian=(),
                                     nnz=0, events=(), outputs=())
        assert template.format("y[0]") in codegen.c_source(fns)
        assert template.format("y_0") in codegen.python_source(fns)
        assert E.evaluate(x ** exponent, {("y", 0): 1.1}) == pow_number(1.1, exponent)
    assert pow_number(1.1, 2.0) == 1.1 * 1.1 and pow_number(1.1, 3.0) == 1.1 * 1.1 * 1.1


def test_evaluate_maps_a_constant_power_s_errors_as_libm_does():
    x = E.symbol("a", 0)
    # pow(+0, -1.5) = +inf and pow(-1e100, 5) = -inf in C; evaluate(ieee=True) gives the same
    assert E.evaluate(x ** -1.5, {("a", 0): 0.0}, ieee=True) == math.inf
    assert E.evaluate(x ** 5.0, {("a", 0): -1e100}, ieee=True) == -math.inf
    assert ieee(pow_number, 0.0, -1.5) == math.inf


def test_the_compiler_does_not_load_the_solver_layer():
    code = ("import sys, cosim.compiler.assembly, cosim.compiler.binding, cosim.compiler.codegen; "
            "print(sorted(m for m in sys.modules if m.startswith('cosim.') and not "
            "m.startswith(('cosim.core', 'cosim.compiler', 'cosim.components'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
