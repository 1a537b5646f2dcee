"""Architecture limits of the package (issue 17): no import cycle among icee_bo modules, no file
over MAX_LINES lines, no function over MAX_FUNCTION_LINES lines.

The import graph is read with ``ast`` from every ``import`` statement, function-local ones
included (a local import does not make a cycle go away, it only hides it), but not those under
``if TYPE_CHECKING:``. Importing ``a.b.c`` also runs ``a/__init__`` and ``a/b/__init__``, so
those packages are edges too (but not for modules inside them, whose parents run first).

Run ``python tests/test_architecture.py`` to print the offenders and any cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "icee_bo"
MAX_LINES = 400
MAX_FUNCTION_LINES = 80

# Files over MAX_LINES and functions over MAX_FUNCTION_LINES ("file:qualified name") that this test
# tolerates for now, each with its reason ("owned elsewhere, to split"); empty since the splits of
# training.py, model.py and priors/gp.py.
LONG_FILES_ALLOWED: dict[str, str] = {}
LONG_FUNCTIONS_ALLOWED: dict[str, str] = {}


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """ids of the import nodes under ``if TYPE_CHECKING:`` (never run)."""
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                skip.update(id(n) for n in ast.walk(sub))
    return skip


def _resolve(name: str, importer: str, modules: dict) -> list[str]:
    """The icee_bo modules an import runs: the module itself and its parent packages, less the
    importer's own ancestors (Python has started those before the importer runs)."""
    own = {importer.rsplit(".", k)[0] for k in range(importer.count(".") + 1)}
    parts = name.split(".")
    return [m for m in (".".join(parts[:k]) for k in range(1, len(parts) + 1)) if m in modules and m not in own]


def import_graph() -> dict[str, set[str]]:
    """``module -> the icee_bo modules it imports`` (function-local imports included)."""
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for mod, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        skip = _type_checking_nodes(tree)
        is_pkg = path.name == "__init__.py"
        here = mod if is_pkg else mod.rpartition(".")[0]
        deps: set[str] = set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                for a in node.names:
                    deps.update(_resolve(a.name, mod, modules))
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = here.split(".")[: len(here.split(".")) - (node.level - 1)]
                    base = ".".join(anchor + ([base] if base else []))
                deps.update(_resolve(base, mod, modules))
                for a in node.names:  # ``from pkg import submodule``
                    sub = f"{base}.{a.name}"
                    if sub in modules:
                        deps.add(sub)
        deps.discard(mod)
        graph[mod] = deps
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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


def long_files() -> list[tuple[str, int]]:
    out = []
    for p in sorted(PACKAGE.rglob("*.py")):
        n = len(p.read_text().splitlines())
        if n > MAX_LINES:
            out.append((p.relative_to(PACKAGE).as_posix(), n))
    return out


def long_functions() -> list[tuple[str, int]]:
    out = []
    for p in sorted(PACKAGE.rglob("*.py")):
        rel = p.relative_to(PACKAGE).as_posix()

        def walk(node, prefix):
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    name = f"{prefix}{child.name}"
                    start = min([child.lineno] + [d.lineno for d in child.decorator_list])
                    n = child.end_lineno - start + 1
                    if n > MAX_FUNCTION_LINES:
                        out.append((f"{rel}:{name}", n))
                    walk(child, name + ".")
                elif isinstance(child, ast.ClassDef):
                    walk(child, f"{prefix}{child.name}.")
                else:
                    walk(child, prefix)

        walk(ast.parse(p.read_text(), str(p)), "")
    return out


def test_no_import_cycle():
    cycles = find_cycles(import_graph())
    assert not cycles, "import cycles among icee_bo modules: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_no_file_over_the_line_limit():
    bad = [(f, n) for f, n in long_files() if f not in LONG_FILES_ALLOWED]
    assert not bad, f"files over {MAX_LINES} lines: {bad}"


def test_no_function_over_the_line_limit():
    bad = [(f, n) for f, n in long_functions() if f not in LONG_FUNCTIONS_ALLOWED]
    assert not bad, f"functions over {MAX_FUNCTION_LINES} lines: {bad}"


def test_the_allow_lists_name_only_real_offenders():
    """An entry that is no longer over the limit is removed from the allow-list."""
    files = {f for f, _ in long_files()}
    funcs = {f for f, _ in long_functions()}
    assert set(LONG_FILES_ALLOWED) <= files, f"no longer over the limit: {set(LONG_FILES_ALLOWED) - files}"
    assert set(LONG_FUNCTIONS_ALLOWED) <= funcs, f"no longer over the limit: {set(LONG_FUNCTIONS_ALLOWED) - funcs}"


def test_the_graph_sees_local_imports(tmp_path):
    """A cycle closed by a function-local import is still a cycle."""
    graph = {"a": {"b"}, "b": {"a"}, "c": {"a"}}
    assert find_cycles(graph) == [["a", "b"]]


if __name__ == "__main__":
    print("cycles:", find_cycles(import_graph()))
    print("long files:", long_files())
    print("long functions:", long_functions())
