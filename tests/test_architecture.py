"""The house rules, checked on the source tree: layers, no import cycles, no god functions.

* Layers (README "Layout"): a module may import only its own layer and the layers below it; nothing in
  the framework imports the application (:mod:`cosim.robot`); components import only the kernel's
  component protocol and expression graph (and each other).
* No import cycle between modules of ``cosim`` (module-level imports, ``TYPE_CHECKING`` blocks excluded).
* Function-local imports only to defer a heavy dependency (pint, scipy, xarray, matplotlib, dask, fmpy,
  sksundae, ...), directly or through the cosim module that loads it: start-up time and optional extras.
  The entry points (``cosim``, ``cosim.api``, ``cosim.cli``) may also defer the layers below them: ``cosim --help`` and
  ``import cosim`` must not pay for numpy and the model stack.
* No function over 80 lines or with cyclomatic complexity over 25 in ``cosim/`` and ``components/``,
  C included (measured by lizard, the tool the README names).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: layer of each top-level part of the package, lowest first; a module may import its own layer and below
LAYERS = [
    ("cosim.core",),
    ("cosim.components",),
    ("cosim.compiler",),
    ("cosim.io",),
    ("cosim.solver",),
    ("cosim.analysis",),
    ("cosim.fmi",),
    ("cosim.sweep",),
    ("cosim.robot", "cosim.design"),
    ("cosim.cli", "cosim.api", "cosim.__main__", "cosim"),
]
#: heavy or optional dependencies a function may import late (start-up time, optional extras), directly or
#: through a cosim module that imports one of them at its top
HEAVY = {"fmpy", "dask", "distributed", "matplotlib", "xarray", "netCDF4", "scipy", "sksundae", "tqdm", "pint",
         "casadi", "fonsim", "cma", "optuna"}
#: the entry points, whose start-up a user waits for (numpy alone takes most of `cosim --help`'s 0.2 s)
ENTRY_POINTS = {"cosim", "cosim.api", "cosim.cli", "cosim.__main__"}
#: what the physics may import of cosim
COMPONENT_ALLOWED = ("cosim.core.component", "cosim.core.expr", "cosim.components")


def _modules() -> dict[str, Path]:
    out = {}
    for base, prefix in ((ROOT / "cosim", "cosim"), (ROOT / "components", "cosim.components")):
        for path in base.rglob("*.py"):
            rel = path.relative_to(base).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out[".".join([prefix, *parts])] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve(module: str, node: ast.ImportFrom | ast.Import) -> list[str]:
    """Absolute names of the cosim modules an import statement reaches."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        if node.level:
            base = module.split(".") if _is_package(module) else module.split(".")[:-1]
            base = base[:len(base) - node.level + 1]
            source = ".".join(base + ([node.module] if node.module else []))
        else:
            source = node.module or ""
        names = [f"{source}.{a.name}" if f"{source}.{a.name}" in MODULES else source for a in node.names]
    out = []
    for name in names:
        while name and name not in MODULES:
            name = name.rpartition(".")[0]
        if name:
            out.append(name)
    return out


def _imports(module: str):
    """(line, target, is_module_level, top-level package imported) for every import in a module."""
    tree = ast.parse(MODULES[module].read_text())
    type_checking = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            type_checking.update(id(n) for n in ast.walk(node))
    level = {id(n) for n in tree.body}
    for stmt in tree.body:      # module-level try/except ImportError and if blocks count as module level
        if isinstance(stmt, (ast.Try, ast.If)):
            level.update(id(n) for n in ast.walk(stmt))
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in type_checking:
            top = (node.names[0].name if isinstance(node, ast.Import) else (node.module or "")).split(".")[0]
            if isinstance(node, ast.ImportFrom) and node.level:
                top = "cosim"
            for target in _resolve(module, node) or [None]:
                yield node.lineno, target, id(node) in level, top


def _layer(module: str) -> int:
    best = None
    for i, names in enumerate(LAYERS):
        for name in names:
            if (module == name or module.startswith(name + ".")) and (best is None or len(name) > best[1]):
                best = (i, len(name))
    assert best is not None, f"{module} is in no layer of LAYERS"
    return best[0]


def test_every_module_belongs_to_a_layer():
    for module in MODULES:
        _layer(module)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_only_its_layer_and_below(module):
    mine = _layer(module)
    bad = [(line, target) for line, target, _, _ in _imports(module)
           if target and _layer(target) > mine]
    assert not bad, f"{module} imports a higher layer: {bad}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m.startswith("cosim.components")))
def test_components_import_only_the_kernel_protocol_and_expressions(module):
    bad = [(line, target) for line, target, _, _ in _imports(module)
           if target and not any(target == a or target.startswith(a + ".") for a in COMPONENT_ALLOWED)]
    assert not bad, f"{module} imports {bad}"


def _heavy_modules() -> set[str]:
    """cosim modules whose import loads a heavy dependency (at module level, directly or through others)."""
    heavy = {m for m in MODULES if any(level and top in HEAVY for _, _, level, top in _imports(m))}
    edges = {m: {t for _, t, level, _ in _imports(m) if level and t} for m in MODULES}
    grown = True
    while grown:
        more = {m for m in MODULES if m not in heavy and edges[m] & heavy}
        heavy |= more
        grown = bool(more)
    return heavy


HEAVY_MODULES = _heavy_modules()


@pytest.mark.parametrize("module", sorted(MODULES))
def test_function_local_imports_only_defer_heavy_dependencies(module):
    bad = [(line, target or top) for line, target, module_level, top in _imports(module)
           if not module_level and top not in HEAVY and target not in HEAVY_MODULES
           and not (module in ENTRY_POINTS and target)]
    assert not bad, f"{module}: function-local imports of {bad} (nothing heavy deferred: import at the top)"


def test_no_import_cycles():
    graph = {m: {t for _, t, level, _ in _imports(m) if level and t and t != m} for m in MODULES}
    # a package's __init__ importing its own submodules is not a cycle of logic: drop package -> child edges
    graph = {m: {t for t in ts if not (_is_package(m) and t.startswith(m + "."))} for m, ts in graph.items()}
    index, low, stack, on, cycles, counter = {}, {}, [], set(), [], [0]

    def visit(v):                              # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_no_god_functions():
    import lizard   # a test dependency (pyproject [test])
    files = [str(p) for d in ("cosim", "components") for p in sorted((ROOT / d).rglob("*"))
             if p.suffix in (".py", ".c")]
    big = []
    for info in lizard.analyze_files(files):
        for f in info.function_list:
            if f.length > 80 or f.cyclomatic_complexity > 25:
                big.append(f"{Path(info.filename).relative_to(ROOT)}:{f.start_line} {f.name} "
                           f"({f.length} lines, complexity {f.cyclomatic_complexity})")
    assert not big, "functions over 80 lines or complexity 25:\n" + "\n".join(big)
