"""The package's imports flow one way, envs <- control <- algos <- analysis <- cli, with no
cycle between modules; deferred imports inside functions count as imports."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "research"
LAYERS = {"configs": 0, "envs": 1, "control": 2, "algos": 3, "analysis": 4, "bench": 4, "cli": 5, "examples": 5}
"""A module may import from its own layer or a lower one; ``research.configs`` (stdlib only) is
the floor, ``research`` itself (it sets the GL backend) is importable from anywhere."""


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Every ``research.*`` module ``path`` imports, at the top or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("research")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("research"):
            found.add(node.module)
            found |= {f"{node.module}.{a.name}" for a in node.names}
    return found


def graph() -> dict[str, set[str]]:
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {name: {m for m in imports_of(path) if m in modules and m != name} for name, path in modules.items()}


def layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYERS.get(parts[1]) if len(parts) > 1 else None


def test_the_graph_sees_the_packages_modules():
    g = graph()
    assert {"research.envs.exo_env", "research.algos.train", "research.cli.train"} <= set(g)
    assert "research.algos.config" in g["research.algos.train"]  # the walker finds real imports


def test_no_module_imports_from_a_higher_layer():
    upward = sorted(f"{a} -> {b}" for a, deps in graph().items() for b in deps
                    if layer(a) is not None and layer(b) is not None and layer(b) > layer(a))
    assert upward == []


def test_no_import_cycle():
    g = graph()
    cycles, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        for dep in sorted(g[node]):
            if state.get(dep) == "open":
                cycles.append(" -> ".join(stack[stack.index(dep):] + [dep]))
            elif dep not in state:
                visit(dep, stack + [dep])
        state[node] = "done"

    for node in sorted(g):
        if node not in state:
            visit(node, [node])
    assert cycles == []


def test_a_made_up_upward_import_is_caught(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from research.analysis.walking import run_walk\n")
    assert "research.analysis.walking" in imports_of(bad)
    assert layer("research.analysis.walking") > layer("research.envs.bad")


@pytest.mark.parametrize("module", ["research.cli", "research.algos.config", "research.analysis.configs",
                                    "research.envs.config"])
def test_the_configs_and_the_parser_import_no_torch(module):
    code = (f"import sys, {module}\n"
            "import research.cli as c; c.build_parser()\n"
            "heavy = [m for m in ('torch', 'torchrl', 'mujoco', 'tensordict', 'gymnasium') if m in sys.modules]\n"
            "print(heavy)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
