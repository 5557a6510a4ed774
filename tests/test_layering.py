"""The import contract of the repository (STYLE.md "The shape of the system").

Every module of ``fleet_env/`` and ``baselines/`` is parsed (not imported) and each of its
import statements resolved to an absolute module name; :data:`RULES` say which edges may not
exist. Imports inside functions are "lazy": some rules only forbid imports at module top.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fleet_env", "baselines")

#: physics, sensing, estimation and control: pure numerics below the simulator
PHYSICS = ("fleet_env.dynamics", "fleet_env.formation", "fleet_env.geometry",
           "fleet_env.validation", "fleet_env.noise", "fleet_env.slam", "fleet_env.control",
           "fleet_env.kernel", "fleet_env.fleet", "fleet_env.world")
#: what the fleet-management building blocks may import (issue 12): numpy, scipy and the
#: bottom and models layers of fleet_env, nothing of the simulator
FLEET_ALLOWED = ("numpy", "scipy", "math", "collections", "dataclasses", "typing",
                 "__future__", "fleet_env.fleet", "fleet_env.validation", "fleet_env.geometry",
                 "fleet_env.formation", "fleet_env.noise")
#: the RL-API, GUI and plotting libraries of the adapter and render layers
ADAPTER_LIBRARIES = ("gymnasium", "pettingzoo", "pygame", "matplotlib", "stable_baselines3")


@dataclass(frozen=True)
class Import:
    """One resolved import statement: ``importer`` imports ``imported`` at ``line``."""

    importer: str
    imported: str
    line: int
    top_level: bool   # runs when the module is imported (not inside a function or class)


@dataclass(frozen=True)
class Rule:
    """Modules under ``importers`` (but not under ``exempt``) may not import modules under
    ``forbidden``, or, with ``only``, anything outside ``only``; with ``top_level_only`` the
    rule ignores lazy imports."""

    name: str
    importers: tuple[str, ...]
    forbidden: tuple[str, ...] = ()
    only: tuple[str, ...] | None = None
    exempt: tuple[str, ...] = ()
    top_level_only: bool = False

    def breaks(self, edge: Import) -> bool:
        if not _under(edge.importer, self.importers) or _under(edge.importer, self.exempt):
            return False
        if self.top_level_only and not edge.top_level:
            return False
        if self.only is not None:
            return not _under(edge.imported, self.only)
        return _under(edge.imported, self.forbidden)


RULES = (
    Rule("fleet_env never imports baselines or benchmarks", ("fleet_env",),
         forbidden=("baselines", "benchmarks")),
    Rule("physics, estimation and control never import the simulator, adapters, render or "
         "RL/plot libraries", PHYSICS,
         forbidden=("fleet_env.sim", "fleet_env.recording", "fleet_env.envs", "fleet_env.render",
                    "baselines", "benchmarks") + ADAPTER_LIBRARIES),
    Rule("geometry and validation are the bottom layer: numpy and the standard library only",
         ("fleet_env.geometry", "fleet_env.validation"),
         only=("numpy", "math", "collections", "typing", "__future__")),
    Rule("fleet_env.fleet is a models-layer package: numpy, scipy, validation, geometry, "
         "formation and noise only", ("fleet_env.fleet",), only=FLEET_ALLOWED),
    Rule("only fleet_env.envs and fleet_env.render import gymnasium/pettingzoo/pygame/"
         "matplotlib/stable_baselines3", ("fleet_env",),
         forbidden=ADAPTER_LIBRARIES, exempt=("fleet_env.envs", "fleet_env.render")),
    Rule("pygame and matplotlib are imported lazily, never at module top", ("fleet_env",),
         forbidden=("pygame", "matplotlib"), top_level_only=True),
    Rule("baselines never imports benchmarks at module top", ("baselines",),
         forbidden=("benchmarks",), top_level_only=True),
)


def _under(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def module_name(path: Path, root: Path) -> str:
    """``fleet_env/slam/ekf.py`` -> ``fleet_env.slam.ekf``; a package's ``__init__.py`` is
    the package."""
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(source: str, module: str, *, is_package: bool = False,
               modules: frozenset[str] = frozenset()) -> list[Import]:
    """The imports of one module's ``source``, resolved to absolute names.

    ``from a import b`` is an import of ``a.b`` when that is one of ``modules`` (a
    submodule), else of ``a``; relative imports are resolved against ``module``.
    """
    package = module.split(".") if is_package else module.split(".")[:-1]
    found: list[Import] = []

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                found.extend(Import(module, alias.name, child.lineno, top)
                             for alias in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    parent = package[:len(package) - child.level + 1]
                    base = ".".join(parent + ([base] if base else []))
                for alias in child.names:
                    sub = f"{base}.{alias.name}"
                    found.append(Import(module, sub if sub in modules else base, child.lineno,
                                        top))
            visit(child, top and not isinstance(
                child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)))

    visit(ast.parse(source), True)
    return found


def import_graph(root: Path, packages: tuple[str, ...] = PACKAGES) -> list[Import]:
    """Every resolved import of every module under ``root/<package>/``."""
    paths = sorted(p for package in packages for p in (root / package).rglob("*.py"))
    modules = frozenset(module_name(p, root) for p in paths)
    return [edge for p in paths
            for edge in imports_of(p.read_text(encoding="utf-8"), module_name(p, root),
                                   is_package=p.name == "__init__.py", modules=modules)]


def violations(edges: list[Import], rules: tuple[Rule, ...] = RULES) -> list[str]:
    """One line per edge that breaks a rule: ``importer:line imports imported (rule)``."""
    return [f"{e.importer}:{e.line} imports {e.imported} ({rule.name})"
            for rule in rules for e in edges if rule.breaks(e)]


# --- the repository keeps the contract ---------------------------------------------------

def test_the_repository_keeps_the_import_contract():
    edges = import_graph(ROOT)
    assert violations(edges) == []


def test_the_graph_is_the_real_one():
    """The checker sees the tree: known edges are found, so an empty violation list means
    something."""
    edges = {(e.importer, e.imported) for e in import_graph(ROOT)}
    importers = {i for i, _ in edges}
    assert {"fleet_env.sim", "fleet_env.slam.ekf", "fleet_env.control.formation_law",
            "baselines.policies.registry"} <= importers
    assert ("fleet_env.slam.ekf", "fleet_env.validation") in edges
    assert ("fleet_env.envs.parallel", "pettingzoo") in edges
    assert ("fleet_env.sim", "fleet_env.kernel") in edges       # `from fleet_env import kernel`
    assert ("fleet_env.control.formation_law", "fleet_env.control.filter") in edges


# --- the checker can fail ----------------------------------------------------------------

@pytest.mark.parametrize("module, source, broken", [
    ("fleet_env.slam.ekf", "from fleet_env.envs import parallel_env\n", "physics"),
    ("fleet_env.control.neural", "import gymnasium as gym\n", "physics"),
    ("fleet_env.kernel", "from fleet_env.sim import FleetSimulator\n", "physics"),
    ("fleet_env.tasks", "import baselines.metrics\n", "never imports baselines"),
    ("fleet_env.geometry", "import scipy.spatial\n", "bottom layer"),
    ("fleet_env.scenarios", "import matplotlib.pyplot as plt\n", "only fleet_env.envs"),
    ("fleet_env.render.frame", "import pygame\n", "lazily"),
    ("baselines.evaluation", "from benchmarks import jobs\n", "baselines never imports"),
    ("fleet_env.fleet.settings", "from fleet_env.config import FleetConfig\n",
     "models-layer package"),
    ("fleet_env.fleet.events", "from fleet_env import kernel\n", "models-layer package"),
])
def test_a_planted_back_edge_is_reported(module, source, broken):
    found = violations(imports_of(source, module))
    assert found and all(module in line for line in found)
    assert any(broken in line for line in found), found


def test_lazy_imports_pass_only_the_top_level_rules():
    plot = "def figure():\n    import matplotlib.pyplot as plt\n"
    jobs = "class Runner:\n    def run(self):\n        from benchmarks import jobs\n"
    assert violations(imports_of(plot, "fleet_env.render.plots")) == []
    assert violations(imports_of(jobs, "baselines.evaluation")) == []
    # lazily or not, fleet_env never reaches benchmarks, nor physics the adapter libraries
    assert violations(imports_of(jobs, "fleet_env.render.plots"))
    assert violations(imports_of(plot, "fleet_env.slam.laser"))


def test_relative_imports_and_planted_files_are_resolved(tmp_path):
    (tmp_path / "fleet_env" / "slam").mkdir(parents=True)
    (tmp_path / "fleet_env" / "envs").mkdir()
    for name in ("fleet_env/__init__.py", "fleet_env/slam/__init__.py",
                 "fleet_env/envs/__init__.py", "fleet_env/envs/parallel.py"):
        (tmp_path / name).write_text("")
    (tmp_path / "fleet_env" / "slam" / "ekf.py").write_text(
        "import numpy as np\nfrom ..envs import parallel\n")
    (tmp_path / "fleet_env" / "slam" / "models.py").write_text("from . import ekf\n")
    edges = import_graph(tmp_path, ("fleet_env",))
    assert {(e.importer, e.imported) for e in edges} >= {
        ("fleet_env.slam.ekf", "fleet_env.envs.parallel"),
        ("fleet_env.slam.models", "fleet_env.slam.ekf")}
    physics_rule = RULES[1].name
    assert violations(edges) == [
        f"fleet_env.slam.ekf:2 imports fleet_env.envs.parallel ({physics_rule})"]
