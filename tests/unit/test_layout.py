"""The package's shape: no import cycles among rig's modules, and rig's own modules imported at the
top of a module, where the graph can be read (imports inside functions are for optional heavy
dependencies only)."""

import ast
from pathlib import Path

import rig

PACKAGE = Path(rig.__file__).parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _imports(tree: ast.Module) -> list[tuple[str, ast.AST]]:
    """(module imported, node) for every import of a rig module in the tree, at any depth: a
    name imported from a package is its submodule when it is one."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node) for a in node.names if a.name.split(".")[0] == "rig"]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.split(".")[0] == "rig":
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.append((sub if sub in MODULES else node.module, node))
    return out


def _graph() -> dict[str, set[str]]:
    return {name: {m for m, _ in _imports(ast.parse(path.read_text()))
                   if m in MODULES and m != name}
            for name, path in MODULES.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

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
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_of_rig_imports_itself_back_through_others():
    assert _cycles(_graph()) == []


def test_rig_modules_are_imported_at_the_top_of_a_module():
    inside = []
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text())
        top = {id(n) for n in tree.body}
        inside += [f"{name}:{node.lineno} imports {module}" for module, node in _imports(tree)
                   if id(node) not in top]
    assert inside == []


def test_no_package_defines_a_name_that_one_of_its_modules_would_replace():
    # importing rig.analysis.X binds X in rig.analysis, over a function X defined there
    clashes = []
    for name, path in MODULES.items():
        if path.name != "__init__.py":
            continue
        defined = {n.name for n in ast.parse(path.read_text()).body
                   if isinstance(n, ast.FunctionDef | ast.ClassDef)}
        clashes += [f"{name}.{sub}" for sub in defined if f"{name}.{sub}" in MODULES]
    assert clashes == []
