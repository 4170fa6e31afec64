"""The source tree stays readable: modules of a few hundred lines that say what they own, packages of at most 15
modules at one level, no import circle (lazy and typing-only imports included), and the control layer does not
import the records layer."""

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
MAX_LINES = 400


def _modules() -> dict:
    out = {}
    for f in (SRC / "chil").rglob("*.py"):
        parts = f.relative_to(SRC).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def _imports(name: str, path: Path, modules: dict) -> set:
    """Every chil module ``name`` imports: at module level, inside functions, and under TYPE_CHECKING."""
    tree = ast.parse(path.read_text())
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            mod = ".".join(base + ([node.module] if node.module else [])) if node.level else node.module or ""
            subs = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in modules]
            targets = subs + ([mod] if len(subs) < len(node.names) else [])
        else:
            continue
        for t in targets:
            while t not in modules and "." in t:
                t = t.rsplit(".", 1)[0]
            if t in modules and t != name:
                found.add(t)
    return found


def _cycles(graph: dict) -> list:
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

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_module_over_400_lines():
    """The package's modules and the tools' (page writers, benchmarks) alike."""
    files = [*_modules().values(), *(SRC.parent / "tools").rglob("*.py")]
    long = {str(f.relative_to(SRC.parent)): n for f in files if (n := len(f.read_text().splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_no_import_circle():
    modules = _modules()
    graph = {name: _imports(name, f, modules) for name, f in modules.items()}
    assert _cycles(graph) == []


def test_control_does_not_import_records():
    modules = _modules()
    bad = [n for n, f in modules.items() if n.startswith("chil.control") and "chil.records" in _imports(n, f, modules)]
    assert bad == []


MAX_MODULES = 15


def test_no_package_has_more_than_15_modules_at_one_level():
    crowded = {}
    for pkg in [p for p in (SRC / "chil").rglob("__init__.py")]:
        n = len([f for f in pkg.parent.glob("*.py") if f.name != "__init__.py"])
        if n > MAX_MODULES:
            crowded[str(pkg.parent.relative_to(SRC))] = n
    assert not crowded, f"packages with more than {MAX_MODULES} modules at one level: {crowded}"


def test_every_module_and_package_says_what_it_owns():
    silent = [
        str(f.relative_to(SRC)) for f in (SRC / "chil").rglob("*.py") if not ast.get_docstring(ast.parse(f.read_text()))
    ]
    assert not silent, f"modules without a docstring saying what they own: {silent}"


def test_public_functions_and_classes_have_a_docstring():
    missing = []
    for f in (SRC / "chil").rglob("*.py"):
        for node in ast.parse(f.read_text()).body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
                if not ast.get_docstring(node):
                    missing.append(f"{f.relative_to(SRC)}:{node.name}")
    assert not missing, f"public functions and classes without a docstring: {missing}"
