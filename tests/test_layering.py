"""The package's import structure: layers point one way and nothing imports in a cycle."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("pgmarl_sumo", "allocation", "analysis", "sumo_nets")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> nx.DiGraph:
    """Every import between project modules, at module level or inside functions."""
    graph = nx.DiGraph()
    modules = {module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    for name, path in modules.items():
        graph.add_node(name)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            for t in targets:
                if t in modules and t != name and not modules[t].name == "__init__.py":
                    graph.add_edge(name, t)
    return graph


def test_no_module_imports_in_a_cycle():
    cycles = list(nx.simple_cycles(import_graph()))
    assert cycles == []


@pytest.mark.parametrize(("layer", "forbidden"), [
    ("allocation", ("pgmarl_sumo", "analysis")),
    ("analysis", ("pgmarl_sumo.sumo",)),
    ("pgmarl_sumo.", ("pgmarl_sumo.sumo",)),
])
def test_layers_point_one_way(layer, forbidden):
    graph = import_graph()
    cli = {"pgmarl_sumo.cli", "pgmarl_sumo.replay_cli"}
    edge_modules = cli | {n for n in graph if n.startswith("pgmarl_sumo.sumo")}
    bad = [(a, b) for a, b in graph.edges if a.startswith(layer) and a not in edge_modules
           and b.startswith(forbidden)]
    assert bad == []


def test_importing_the_package_loads_neither_sumo_nor_pandas_nor_matplotlib():
    heavy = ("sumolib", "libsumo", "traci", "pandas", "matplotlib")
    code = f"import sys, pgmarl_sumo; print(sorted(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


def test_every_public_name_resolves():
    import pgmarl_sumo

    for name in pgmarl_sumo.__all__:
        assert getattr(pgmarl_sumo, name) is not None
