"""depi's modules import each other at module top only, in one direction: no cycles.

Read from the source with ``ast`` (no importing), so a cycle hidden by an import inside a
function is found too: such imports are refused outright.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "depi"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def depi_imports(tree: ast.AST) -> list[tuple[str, ast.stmt]]:
    """(imported depi module, statement) for every import of a depi module in ``tree``."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, node) for a in node.names if a.name.split(".")[0] == "depi"]
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "depi":
            for a in node.names:  # `from depi.kernels import hmc` imports the module depi.kernels.hmc
                sub = f"{node.module}.{a.name}"
                found.append((sub if sub in MODULES else node.module, node))
    return found


def graph() -> dict[str, set[str]]:
    return {name: {m for m, _ in depi_imports(ast.parse(path.read_text()))} - {name} for name, path in MODULES.items()}


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """A cycle as a list of modules (first == last), or None."""
    state, stack = {}, []

    def visit(u):
        state[u] = "open"
        stack.append(u)
        for v in sorted(edges.get(u, ())):
            if state.get(v) == "open":
                return stack[stack.index(v):] + [v]
            if v not in state and (cycle := visit(v)):
                return cycle
        state[u] = "done"
        stack.pop()
        return None

    for u in sorted(edges):
        if u not in state and (cycle := visit(u)):
            return cycle
    return None


@pytest.mark.parametrize("name", sorted(MODULES))
def test_depi_imports_are_at_module_top(name):
    tree = ast.parse(MODULES[name].read_text())
    top = {id(node) for node in tree.body}
    top |= {id(n) for node in tree.body if isinstance(node, ast.If) for n in node.body}  # `if TYPE_CHECKING:`
    inner = [(m, node.lineno) for m, node in depi_imports(tree) if id(node) not in top]
    assert not inner, f"{MODULES[name].name}: depi imports inside functions or classes: {inner}"


def test_no_import_cycles():
    edges = graph()
    assert "depi.sampler" in edges and "depi.burnin" in edges["depi.sampler"]  # the graph is read
    cycle = find_cycle(edges)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_cycle_finder_finds_cycles():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
