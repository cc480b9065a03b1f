"""The import contract: the package's layers import only downward, and nothing imports in a cycle.

Every import counts — at module level and inside functions — read from the source with
``ast`` (nothing is imported).  The layers, lowest first, are ``LAYERS`` (the same table as
``docs/architecture.md``): a module may import its own layer and the layers below it.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
# (physical folder, package name) of the installed package's parts (pyproject's package-dir)
SOURCES = ((REPO / "sqp_robust", "sqp_robust"), (REPO / "models", "sqp_robust.models"),
           (REPO / "codegen", "sqp_robust.codegen"))

# lowest first; a module belongs to the longest prefix that names it
LAYERS = (
    ("common", ("sqp_robust.common",)),
    ("model definition", ("sqp_robust.model", "sqp_robust.model.definition")),
    ("built-in models", ("sqp_robust.models",)),
    ("codegen", ("sqp_robust.codegen",)),
    ("compiled model", ("sqp_robust.model.compiled", "sqp_robust.model.kernels",
                        "sqp_robust.model.evaluation", "sqp_robust.model.kinds",
                        "sqp_robust.model._numba_kernels", "sqp_robust.model._numba_point",
                        "sqp_robust.model.usermodel",
                        "sqp_robust.model.codecache")),
    ("problem", ("sqp_robust.problem",)),
    ("simulation", ("sqp_robust.simulation",)),
    ("tubes", ("sqp_robust.tubes",)),
    ("results", ("sqp_robust.results",)),
    ("replay", ("sqp_robust.replays",)),
    ("solver", ("sqp_robust.solver",)),
    ("analysis", ("sqp_robust.analysis",)),
    ("control", ("sqp_robust.control",)),
    ("plotting", ("sqp_robust.plotting",)),
    ("cli", ("sqp_robust.cli",)),
    ("front door", ("sqp_robust", "sqp_robust.__main__", "sqp_robust._moved")),
)


def modules() -> dict[str, Path]:
    found = {}
    for folder, package in SOURCES:
        for path in folder.rglob("*.py"):
            if "generated" in path.parts:
                continue
            parts = path.relative_to(folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join((package,) + parts)] = path
    return found


def layer_of(module: str) -> int:
    best, level = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, level = len(prefix), i
    if level is None:
        raise AssertionError(f"{module} is in no layer of tests/project/test_layers.py")
    return level


def imports(module: str, path: Path, known: dict) -> set[str]:
    """The package's modules that ``module`` imports (resolved to the longest known name)."""
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            while name and name not in known:
                name = name.rpartition(".")[0]
            if name and name != module and not module.startswith(name + "."):
                out.add(name)
    return out


def graph() -> dict[str, set[str]]:
    known = modules()
    return {m: imports(m, p, known) for m, p in known.items()}


def upward_imports(edges: dict[str, set[str]]) -> list[str]:
    return sorted(f"{m} ({LAYERS[layer_of(m)][0]}) imports {t} ({LAYERS[layer_of(t)][0]})"
                  for m, targets in edges.items() for t in targets
                  if layer_of(t) > layer_of(m))


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    component = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        component.append(w)
                        if w == v:
                            break
                    if len(component) > 1:
                        out.append(sorted(component))
    return out


def test_every_module_is_in_a_layer():
    for module in modules():
        layer_of(module)


def test_imports_run_only_downward():
    assert upward_imports(graph()) == []


def test_no_import_cycles():
    assert cycles(graph()) == []


def test_an_injected_upward_import_is_caught(tmp_path):
    """The contract can fail: a solver module importing the CLI is reported."""
    edges = graph()
    injected = "sqp_robust.solver.sqp (solver) imports sqp_robust.cli.main (cli)"
    assert injected not in upward_imports(edges)
    edges["sqp_robust.solver.sqp"] = edges["sqp_robust.solver.sqp"] | {"sqp_robust.cli.main"}
    assert injected in upward_imports(edges)


def test_an_injected_cycle_is_caught():
    edges = graph()
    edges["sqp_robust.problem.layout"] = edges["sqp_robust.problem.layout"] | {
        "sqp_robust.solver.nlp"}
    assert any("sqp_robust.problem.layout" in c and "sqp_robust.solver.nlp" in c
               for c in cycles(edges))


def test_the_reader_sees_function_level_imports(tmp_path):
    path = tmp_path / "m.py"
    path.write_text("def f():\n    from sqp_robust.cli.main import main\n")
    known = {"sqp_robust.cli.main": None, "sqp_robust.solver.x": None}
    assert imports("sqp_robust.solver.x", path, known) == {"sqp_robust.cli.main"}


def test_hand_written_modules_stay_small():
    large = {m for m, p in modules().items() if len(p.read_text().splitlines()) > 500}
    assert large == set(), sorted(large)


def test_no_hand_written_function_of_80_lines():
    long = set()
    for module, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if node.end_lineno - node.lineno + 1 >= 80:
                    long.add(f"{module}.{node.name}")
    assert long == set(), sorted(long)
