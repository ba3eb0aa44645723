"""The installed package keeps its shape: modules, classes and functions of a
readable size, and no import cycles between its modules (lazy imports inside
functions count too: they would only hide a cycle)."""
import ast
import os

import pytest

import fantrack

PACKAGE = os.path.dirname(fantrack.__file__)
MAX_MODULE_LINES = 450
MAX_CLASS_LINES = 265          # "about 250"
MAX_FUNCTION_CODE_LINES = 60   # its docstring not counted


def _modules():
    found = {}
    for folder, _, files in os.walk(PACKAGE):
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                dotted = os.path.relpath(path, os.path.dirname(PACKAGE))[:-3].replace(os.sep, ".")
                found[dotted.removesuffix(".__init__")] = path
    return found


MODULES = _modules()
TREES = {name: ast.parse(open(path, encoding="utf-8").read()) for name, path in MODULES.items()}


def test_the_package_is_there():
    assert {"fantrack", "fantrack.tracking.tracker", "fantrack.method.motion",
            "fantrack.review.session", "fantrack.io.sources"} <= set(MODULES)
    # What the cycle test reads: module-level and lazy imports, absolute and relative.
    assert "fantrack.tracking.history" in _imports("fantrack.tracking.tracker",
                                                   TREES["fantrack.tracking.tracker"])
    assert "fantrack.review.session" in _imports("fantrack.commands", TREES["fantrack.commands"])


@pytest.mark.parametrize("name", sorted(MODULES))
def test_sizes(name):
    path, tree = MODULES[name], TREES[name]
    lines = open(path, encoding="utf-8").read().count("\n")
    assert lines <= MAX_MODULE_LINES, f"{name}: {lines} lines"
    too_long = []
    for node in ast.walk(tree):
        length = node.end_lineno - node.lineno + 1 if hasattr(node, "end_lineno") else 0
        if isinstance(node, ast.ClassDef) and length > MAX_CLASS_LINES:
            too_long.append(f"class {node.name}: {length} lines")
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node, clean=False)
            code = length - (len(doc.splitlines()) if doc else 0)
            if code > MAX_FUNCTION_CODE_LINES:
                too_long.append(f"{node.name}: {code} lines of code")
    assert not too_long, f"{name}: {too_long}"


def _imports(name, tree):
    """The package's modules that module ``name`` imports, anywhere in it
    but under ``if TYPE_CHECKING:``."""
    package = name if MODULES[name].endswith("__init__.py") else name.rpartition(".")[0]
    skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
            and "TYPE_CHECKING" in ast.unparse(node.test) for n in ast.walk(node)}
    out = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name in MODULES)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            for alias in node.names:
                full = f"{base}.{alias.name}"
                if full in MODULES:
                    out.add(full)
                elif base in MODULES and not alias.name.startswith("_"):
                    out.add(base)
    out.discard(name)
    return out


def test_no_import_cycles():
    graph = {name: _imports(name, tree) for name, tree in TREES.items()}
    # The package's __init__ gathers the public API from everywhere; a module
    # that imports ``fantrack`` itself would be a cycle through it.
    assert not [m for m, deps in graph.items() if "fantrack" in deps], \
        [m for m, deps in graph.items() if "fantrack" in deps]
    graph["fantrack"] = set()
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == "open":
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, cycles


def test_stages_are_layered():
    """The method's equations import no tracking, matching no tracking, the
    tracking no review: each stage builds on the ones below it only."""
    below = {"method": set(), "matching": {"method"}, "tracking": {"method", "matching"},
             "io": {"method", "matching", "tracking"}}
    wrong = []
    for name, tree in TREES.items():
        stage = name.split(".")[1] if name.count(".") >= 2 else None
        if stage not in below:
            continue
        for dep in _imports(name, tree):
            other = dep.split(".")[1] if dep.count(".") >= 2 else None
            if other is not None and other != stage and other not in below[stage] \
                    and other in below.keys() | {"review", "synthetic"}:
                wrong.append(f"{name} imports {dep}")
    assert not wrong, wrong


def test_kernel_units_are_of_a_readable_size(repo_root):
    """The compiled kernel is several units (csrc/fantrack/*.pyx, their shared
    declarations in .pxd files), each within the module limit too."""
    units = sorted((repo_root / "csrc" / "fantrack").glob("*.pyx"))
    assert len(units) >= 4
    long = {u.name: n for u in units if (n := u.read_text().count("\n")) > MAX_MODULE_LINES}
    assert not long, long
