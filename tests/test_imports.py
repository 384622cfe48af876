"""The Python packages follow the data flow: no import cycle, and every stage imports only from
stages before it (checked on the source with ``ast``, imports inside functions included)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("codegen", "hil", "bench", "report")
# The order data flows in; a module may import from its own stage or any earlier one.
STAGES = ["codegen.numerics", "codegen.files", "codegen.inputs", "codegen.model",
          "codegen.analysis", "codegen.synthesis", "codegen.implement", "codegen.verify",
          "codegen.pipeline", "codegen.output", "codegen.cli", "codegen.__main__",
          "hil.vm", "hil.sim", "hil.can", "hil.cli", "hil.__main__", "bench", "report"]


def module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in sorted((REPO / pkg).rglob("*.py"))}


def imports(path: Path, known: set[str]) -> set[str]:
    """Modules of ours that ``path`` imports (``from a import b`` counts ``a.b`` when a module)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        found |= {n for n in names if n in known}
    return found


def stage(module: str) -> int:
    best = [i for i, s in enumerate(STAGES) if module == s or module.startswith(s + ".")]
    assert best, f"{module}: not in any stage of tests/test_imports.py"
    return best[-1]


GRAPH = {m: imports(p, set(modules())) - {m} for m, p in modules().items()}


def test_no_import_cycle():
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for dep in sorted(GRAPH[m]):
            if state.get(dep) == 1:
                cycle = stack[stack.index(dep):] + [dep]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if dep not in state:
                visit(dep)
        stack.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if "." in m or m in PACKAGES))
def test_imports_only_from_earlier_stages(module):
    if module in PACKAGES:
        return
    late = sorted(d for d in GRAPH[module] if d not in PACKAGES and stage(d) > stage(module))
    assert not late, f"{module} imports later stages: {late}"


def test_vm_runner_imports_nothing_from_hil():
    assert not {d for d in GRAPH["hil.vm"] if d.startswith("hil")}
