"""The package's rooms and the one direction of their imports.

``core`` ← ``grid``, ``sumo`` ← ``runs`` ← ``cli``; ``grid`` and ``sumo`` never import
each other; the algorithm libraries import nothing of the project. Checked on the
source (every import, at module level or inside functions) and, for the SUMO
worker, on what a fresh interpreter actually loads.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("pgmarl_sumo", "allocation", "analysis", "sumo_nets")
#: room -> the rooms it may import (itself included)
ALLOWED = {
    "allocation": {"allocation"},
    "analysis": {"analysis"},
    "core": {"core", "allocation"},
    "grid": {"core", "grid", "allocation"},
    "sumo": {"core", "sumo", "allocation", "analysis", "sumo_nets"},
    "sumo_nets": {"core"},
    "runs": {"core", "grid", "sumo", "runs", "allocation", "analysis", "sumo_nets"},
    "cli": {"core", "grid", "sumo", "runs", "cli", "allocation", "analysis", "sumo_nets"},
}
#: scripts, not library modules: what they may import besides their room's
SCRIPTS = {"pgmarl_sumo.sumo_nets.generate": {"grid"}}
TOP_LEVEL_MODULES = {"pgmarl_sumo", "pgmarl_sumo.__main__"}


def module_name(path: Path) -> str:
    """The import name of a source file; the top-level library folders install inside the package."""
    parts = path.relative_to(ROOT).with_suffix("").parts
    parts = parts[:-1] if parts[-1] == "__init__" else parts
    return ".".join(parts if parts[0] == "pgmarl_sumo" else ("pgmarl_sumo", *parts))


def room(module: str) -> str:
    return module.split(".")[1]


def modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def import_graph() -> nx.DiGraph:
    """Every import between project modules, at module level or inside functions."""
    mods = modules()
    graph = nx.DiGraph()
    for name, path in mods.items():
        graph.add_node(name)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            for t in targets:
                if t in mods and t != name and mods[t].name != "__init__.py":
                    graph.add_edge(name, t)
    return graph


def test_no_module_imports_in_a_cycle():
    assert list(nx.simple_cycles(import_graph())) == []


def test_every_module_lives_in_a_room():
    loose = sorted(m for m in modules() if m not in TOP_LEVEL_MODULES and room(m) not in ALLOWED)
    assert loose == []
    top = [p.name for p in (ROOT / "pgmarl_sumo").glob("*.py")]
    assert len(top) <= 3, top


def violations(graph: nx.DiGraph) -> list[tuple[str, str]]:
    """The imports of ``graph`` against the rooms' direction."""
    return [(a, b) for a, b in graph.edges if a not in TOP_LEVEL_MODULES
            and room(b) not in ALLOWED[room(a)] | SCRIPTS.get(a, set())]


def test_imports_point_one_way():
    assert violations(import_graph()) == []


@pytest.mark.parametrize(("a", "b"), [
    ("pgmarl_sumo.sumo.env", "pgmarl_sumo.grid.fleet"), ("pgmarl_sumo.grid.kernel", "pgmarl_sumo.sumo.sim"),
    ("pgmarl_sumo.core.policy_file", "pgmarl_sumo.runs.outputs"),
    ("pgmarl_sumo.sumo.job", "pgmarl_sumo.runs.executor"),
    ("pgmarl_sumo.runs.sweep", "pgmarl_sumo.cli.common"),
    ("pgmarl_sumo.allocation.cbs", "pgmarl_sumo.core.topology"),
])
def test_an_import_against_the_direction_is_caught(a, b):
    graph = import_graph()
    graph.add_edge(a, b)
    assert violations(graph) == [(a, b)]


def test_a_sumo_worker_loads_nothing_of_the_grid():
    unwanted = ("pgmarl_sumo.grid", "pgmarl_sumo.allocation.cbs", "pgmarl_sumo.allocation.prioritized",
                "pgmarl_sumo.runs.paper", "pgmarl_sumo.runs.ablation")
    code = ("import sys, pgmarl_sumo.runs.executor, pgmarl_sumo.sumo.worker; "
            f"print(sorted(m for m in sys.modules if m.startswith({unwanted!r})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


def test_importing_the_package_loads_neither_sumo_nor_pandas_nor_matplotlib():
    heavy = ("sumolib", "libsumo", "traci", "pandas", "matplotlib")
    code = f"import sys, pgmarl_sumo; print(sorted(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


def test_every_public_name_resolves():
    import pgmarl_sumo

    for name in pgmarl_sumo.__all__:
        assert getattr(pgmarl_sumo, name) is not None


def test_a_users_analysis_py_shadows_nothing(tmp_path):
    """A notebook folder holding analysis.py, allocation.py and sumo_nets.py: the package's own run."""
    for name in ("analysis", "allocation", "sumo_nets"):
        (tmp_path / f"{name}.py").write_text("raise ImportError('the user\\'s own module was imported')\n")
    code = ("from pgmarl_sumo.analysis.stats import wilson; "
            "from pgmarl_sumo.allocation.routing import next_hops; "
            "from pgmarl_sumo import sumo_nets; print(sumo_nets.scenario_path().name)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert (out.returncode, out.stdout.strip()) == (0, "district10.sumocfg"), out.stderr
    cli = subprocess.run([sys.executable, "-m", "pgmarl_sumo", "run", "--help"], capture_output=True,
                         text=True, cwd=tmp_path)
    assert cli.returncode == 0 and "--close" in cli.stdout, cli.stderr
