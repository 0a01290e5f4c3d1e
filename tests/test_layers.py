"""The house rules of the package, checked on its source: layers, no import cycle, module size."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Layers, lowest first: a module may import its own layer and the ones below, never one above.
LAYERS = [
    {"version", "spatial", "config", "config_fields", "config_migration", "phases", "_checks"},
    {"model", "kernels"},
    {"engines", "sweep", "io"},
    {"runtime"},
    {"devices"},
    {"control"},
    {"tasks"},
    {"tools", "margin_study"},
    {"cli", "", "__main__", "api"},  # "" and api: the package's public API (wamhand_warp/__init__.py, api.py)
]
MAX_LINES = 600


def _modules() -> dict[str, Path]:
    out = {}
    for top in ("wamhand_warp", "kernels", "cli"):
        for p in (ROOT / top).rglob("*.py"):
            parts = list(p.relative_to(ROOT).with_suffix("").parts)
            if parts[0] != "wamhand_warp":
                parts = ["wamhand_warp", *parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


def _runtime_imports(tree: ast.AST, type_checking: bool = False):
    """ImportFrom / Import nodes, lazy ones (inside functions) included; TYPE_CHECKING blocks only with
    ``type_checking`` (an import for the type checker closes a circle as much as any)."""
    skip = set()
    for node in ast.walk(tree):
        if not type_checking and isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in skip:
            yield node


def _graph(type_checking: bool = False) -> dict[str, set[str]]:
    mods = _modules()

    def resolve(name: str) -> str:
        while name and name not in mods:
            name = name.rsplit(".", 1)[0] if "." in name else ""
        return name

    graph = {}
    for name, path in mods.items():
        deps = set()
        for node in _runtime_imports(ast.parse(path.read_text()), type_checking):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("wamhand_warp"):
                for alias in node.names:
                    deps.add(resolve(f"{node.module}.{alias.name}"))
            elif isinstance(node, ast.Import):
                deps.update(resolve(a.name) for a in node.names if a.name.startswith("wamhand_warp"))
        deps.discard(name)
        deps.discard("")
        graph[name] = deps
    return graph


def _layer(module: str) -> int:
    parts = module.split(".")
    key = parts[1] if len(parts) > 1 else ""
    return next(i for i, layer in enumerate(LAYERS) if key in layer)


def test_no_import_cycle_lazy_imports_included():
    """Find no cycle among the package's modules (imports inside functions and TYPE_CHECKING ones count)."""
    graph = _graph(type_checking=True)
    state: dict[str, int] = {}
    cycles = []

    def visit(v, stack):
        state[v] = 1
        stack.append(v)
        for w in sorted(graph[v]):
            if state.get(w) == 1:
                cycles.append(stack[stack.index(w):] + [w])
            elif w not in state:
                visit(w, stack)
        stack.pop()
        state[v] = 2

    for v in sorted(graph):
        if v not in state:
            visit(v, [])
    assert cycles == []


def test_lower_layers_never_import_higher_ones():
    """Check every import against the layer order of LAYERS (model < engines < ... < cli), leaf modules aside."""
    graph = _graph()
    # a leaf module (it imports nothing of the package: the version, the native library's loader) can
    # close no cycle and carries no layer's logic: any layer may ask it
    bad = [f"{m} -> {d}" for m, deps in graph.items() for d in deps if _layer(d) > _layer(m) and graph[d]]
    assert bad == []


@pytest.mark.parametrize("path", sorted(_modules().values()), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_module_is_short_and_says_what_it_owns(path):
    """Keep each module under MAX_LINES lines, opening with a docstring."""
    text = path.read_text()
    assert len(text.splitlines()) <= MAX_LINES
    assert ast.get_docstring(ast.parse(text)), "module docstring missing"


def test_kernels_launched_outside_their_module_have_public_names():
    """Find no private kernel (``_name_kernel``) referenced outside kernels/: a kernel another module
    launches is part of kernels/' interface."""
    import re

    private = re.compile(r"(?:\.|import )_[a-z0-9_]+_kernel\b")
    bad = [f"{p.relative_to(ROOT)}: {m.group(0)}" for top in ("wamhand_warp", "cli") for p in (ROOT / top).rglob("*.py")
           for m in private.finditer(p.read_text())]  # fmt: skip
    assert bad == []


def test_io_sweep_and_runtime_name_no_task():
    """Find no task named in io/, sweep/ or runtime/: a task is declared once, in its folder, and the
    layers below are given what they need by the caller that holds its descriptor."""
    import re

    word = re.compile(r"case_study|CaseStudy")
    bad = [f"{p.relative_to(ROOT)}:{i}" for layer in ("io", "sweep", "runtime")
           for p in sorted((ROOT / "wamhand_warp" / layer).rglob("*.py"))
           for i, line in enumerate(p.read_text().splitlines(), 1) if word.search(line)]  # fmt: skip
    assert bad == []
