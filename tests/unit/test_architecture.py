"""The package's shape, checked from its source: no import cycles, no private names imported across
modules, a reason beside every import inside a function, and no overlong function.

The import graph counts every ``import`` and ``from ... import`` of a jmpm module, at module level
or inside a function (an import inside a function is still a dependency; moving it there only hides
a cycle).  Imports under ``if TYPE_CHECKING:`` are annotations only and are not counted.
"""

import ast
import pathlib

SRC = pathlib.Path(__file__).resolve().parents[2] / "src" / "jmpm"
MAX_FUNCTION_LINES = 80


def _modules():
    """{dotted module name: parsed tree} of every module under src/jmpm."""
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = (path, ast.parse(path.read_text(), filename=str(path)))
    return out


def _type_checking_nodes(tree):
    """The nodes inside ``if TYPE_CHECKING:`` blocks."""
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", getattr(node.test, "attr", None)) == "TYPE_CHECKING":
            skip.update(id(n) for n in ast.walk(node))
    return skip


def _imports(name, tree, modules):
    """[(imported module, names imported from it, node)] of the jmpm modules `name` imports."""
    skip = _type_checking_nodes(tree)
    package = name if (SRC.parent / name.replace(".", "/") / "__init__.py").exists() else name.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [(a.name, (), node) for a in node.names if a.name.split(".")[0] == "jmpm"]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            if base.split(".")[0] != "jmpm":
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                if sub in modules:  # `from jmpm.io import hdf5`: the submodule
                    out.append((sub, (), node))
                else:
                    out.append((base, (a.name,), node))
    return out


def _graph():
    modules = _modules()
    graph = {m: set() for m in modules}
    for name, (_, tree) in modules.items():
        for target, _, _ in _imports(name, tree, modules):
            if target in modules and target != name:
                graph[name].add(target)
    return graph


def _cycles(graph):
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, comps = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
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
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return comps


def _is_package_init(name):
    return (SRC.parent / name.replace(".", "/") / "__init__.py").exists()


def test_the_import_graph_has_no_cycle():
    """A package's ``__init__`` re-exports its modules' names, so an edge into a package counts as
    an edge into the package's ``__init__`` only; the lazy attributes of ``jmpm/__init__`` are not
    imports."""
    cycles = _cycles(_graph())
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_the_checker_sees_a_cycle_through_an_import_inside_a_function():
    tree_a = ast.parse("import jmpm.b\n")
    tree_b = ast.parse("def f():\n    from jmpm.a import g\n    return g\n")
    modules = {"jmpm.a": (None, tree_a), "jmpm.b": (None, tree_b)}
    graph = {m: {t for t, _, _ in _imports(m, tree, modules) if t in modules and t != m} for m, (_, tree) in modules.items()}
    assert _cycles(graph) == [["jmpm.a", "jmpm.b"]]


def test_no_module_imports_another_modules_private_names():
    modules = _modules()
    bad = []
    for name, (path, tree) in modules.items():
        for target, names, node in _imports(name, tree, modules):
            for n in names:
                if n.startswith("_") and not n.startswith("__") and target != name:
                    bad.append(f"{path.relative_to(SRC.parent)}:{node.lineno} imports {target}.{n}")
    assert not bad, "\n".join(bad)


def test_every_import_inside_a_function_says_why():
    """An import inside a function carries a comment on its line or the line above (why it is not
    at the top: an optional dependency, a heavy module the command may not need, ...)."""
    bad = []
    for _, (path, tree) in _modules().items():
        lines = path.read_text().splitlines()
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    here = lines[node.lineno - 1]
                    above = lines[node.lineno - 2].strip() if node.lineno > 1 else ""
                    if "#" not in here and not above.startswith("#"):
                        bad.append(f"{path.relative_to(SRC.parent)}:{node.lineno}: {here.strip()}")
    assert not bad, "imports inside functions without a reason:\n" + "\n".join(sorted(set(bad)))


def test_no_function_is_longer_than_the_limit():
    """Lines of a function's body, its docstring excluded (a nested function counts in its parent)."""
    long = []
    for _, (path, tree) in _modules().items():
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            body = fn.body
            if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant):
                body = body[1:]
            if not body:
                continue
            n = body[-1].end_lineno - body[0].lineno + 1
            if n > MAX_FUNCTION_LINES:
                long.append((n, f"{path.relative_to(SRC.parent)}:{fn.lineno} {fn.name}"))
    listing = "\n".join(f"{n:4d} {w}" for n, w in sorted(long, reverse=True))
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines:\n{listing}"
