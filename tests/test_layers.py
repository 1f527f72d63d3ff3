"""The package's import structure: lower layers never import higher ones, and no
module imports one that imports it back (function-level imports included; imports
made only for type checking are not counted)."""

from __future__ import annotations

import ast
from pathlib import Path

from tests.helpers import ROOT

#: repository folder -> installed package (pyproject.toml's package-dir)
FOLDERS = {"core": "graspling", "memory": "graspling.memory", "perception": "graspling.perception",
           "concepts": "graspling.concepts", "grasping": "graspling.grasping",
           "sim": "graspling.sim", "evaluation": "graspling.evaluation"}
#: which layers each may import (ARCHITECTURE.md's table; the top package is shared by all)
ALLOWED = {"graspling": set(), "memory": set(), "perception": {"memory"}, "concepts": {"memory"},
           "grasping": {"perception"}, "sim": {"perception", "grasping"},
           "evaluation": {"memory", "perception", "concepts", "grasping", "sim"}}


def _modules() -> dict[str, tuple[Path, bool]]:
    out = {}
    for folder, package in FOLDERS.items():
        for path in (ROOT / folder).rglob("*.py"):
            parts = [p for p in path.relative_to(ROOT / folder).with_suffix("").parts
                     if p != "__init__"]
            out[".".join([package, *parts])] = (path, path.name == "__init__.py")
    return out


def _runtime_imports(tree: ast.Module):
    for node in tree.body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        for sub in ast.walk(node):
            if isinstance(sub, (ast.Import, ast.ImportFrom)):
                yield sub


def import_graph() -> dict[str, set[str]]:
    modules = _modules()
    graph = {}
    for name, (path, is_package) in modules.items():
        package = name if is_package else name.rsplit(".", 1)[0]
        targets = set()
        for node in _runtime_imports(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            else:
                if node.level:
                    base = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module
                names = [module] + [f"{module}.{alias.name}" for alias in node.names]
            targets |= {t for t in names if t in modules and t != name}
        if is_package:  # a package re-exporting its own modules is not a circle
            targets = {t for t in targets if not t.startswith(name + ".")}
        graph[name] = targets
    return graph


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ALLOWED else "graspling"


def test_lower_layers_never_import_higher_ones():
    wrong = sorted(f"{m} -> {t}" for m, targets in import_graph().items() for t in targets
                   if _layer(t) not in {_layer(m), "graspling"} | ALLOWED[_layer(m)])
    assert wrong == []


def test_no_import_circles():
    graph = import_graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert circles == []


def test_the_graph_sees_the_imports_it_checks():
    graph = import_graph()
    assert "graspling.memory.db" in graph["graspling.memory.store"]
    assert "graspling.evaluation.parallel" in graph["graspling.evaluation.teacher"]


def test_scenarios_talk_to_the_robot_and_the_world_through_their_methods():
    # grasp trials, serving a meal and acquisition use SimulatedRobot and TabletopWorld,
    # never the arm, the hand or the physics client behind them
    offending = []
    for path in sorted((ROOT / "evaluation").rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
                if any(n.split(".")[0] == "pybullet" for n in names):
                    offending.append(f"{path.name}:{node.lineno} imports pybullet")
            if isinstance(node, ast.Attribute) and node.attr in ("arm", "hand", "client") \
                    and isinstance(node.value, ast.Name) and node.value.id in ("robot", "world"):
                offending.append(f"{path.name}:{node.lineno} uses {node.value.id}.{node.attr}")
    assert not offending, offending
