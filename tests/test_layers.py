"""The package's layers: every module imports only its own layer and the
layers below it, and no two modules import each other, directly or through
others (imports inside functions count too)."""

import ast
from pathlib import Path

import dmarl_jax

ROOT = Path(dmarl_jax.__file__).parent
#: Lowest first; the command lines (top-level modules) sit above everything.
LAYERS = ("core", "agents", "train", "config", "interop", "engine", "report", "cli_common", "baselines")
CLI = ("sweep", "sweep_flags", "control", "plots", "export")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in ROOT.rglob("*.py")}


def imports(name: str) -> set[str]:
    """The dmarl_jax modules that module ``name`` imports, anywhere in it."""
    tree = ast.parse(MODULES[name].read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("dmarl_jax"))
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("dmarl_jax"):
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(sub if sub in MODULES else node.module)
    return out - {name}


def layer(name: str) -> int:
    parts = name.split(".")
    if len(parts) == 1:
        return len(LAYERS) + 1  # the package itself, above the command lines
    if parts[1] in CLI:
        return len(LAYERS)
    return LAYERS.index(parts[1])


def test_every_module_is_in_a_layer():
    for name in MODULES:
        parts = name.split(".")
        assert len(parts) == 1 or parts[1] in LAYERS + CLI, name


def test_imports_go_down_only():
    bad = [(a, b) for a in MODULES for b in imports(a) if layer(b) > layer(a)]
    assert not bad, bad
    # The command lines import nothing of each other's (sweep_flags is the sweep command's own).
    command = lambda name: name.split(".")[1].removesuffix("_flags")
    assert not [
        (a, b) for a in MODULES for b in imports(a) if layer(a) == layer(b) == len(LAYERS) and command(a) != command(b)
    ]


def test_no_module_imports_the_package_root():
    # The root loads interop (make, the Gymnasium ids) on use: a module below it that imported it would sit above it.
    assert not [a for a in MODULES if a != "dmarl_jax" and "dmarl_jax" in imports(a)]


def test_no_import_cycles():
    graph = {a: imports(a) for a in MODULES}
    state: dict = {}

    def visit(node, path):
        if state.get(node) == "done":
            return
        assert state.get(node) != "open", " -> ".join(path + [node])
        state[node] = "open"
        for nxt in graph.get(node, ()):
            visit(nxt, path + [node])
        state[node] = "done"

    for node in graph:
        visit(node, [])


def test_the_schema_imports_no_training_and_no_engine():
    reach, todo = set(), ["dmarl_jax.config.schema"]
    while todo:
        m = todo.pop()
        for b in imports(m):
            if b not in reach:
                reach.add(b)
                todo.append(b)
    assert not [m for m in reach if layer(m) >= LAYERS.index("train")], sorted(reach)
