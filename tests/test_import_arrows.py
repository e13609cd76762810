"""Import arrows point down (ARCHITECTURE §2): ``vtgrasp_cli -> stages/<stage>.py ->
stages/<part>/``, with the geometry floor at the bottom.

Every module of ``stages/`` and ``vtgrasp_cli/`` is read with ``ast`` (not imported), so imports
inside functions, under ``TYPE_CHECKING`` and through ``importlib.import_module("...")`` count
too. The rules:

(a) ``stages.models``, ``stages.control`` and ``stages.sim`` import neither ``stages.planning``
    nor ``stages.perception``;
(b) no part package (``stages/<pkg>/``) imports a stage module (``stages/<name>.py``);
(c) ``stages.geometry`` imports no other ``stages`` module (the exception tree
    ``stages.errors``, which imports nothing, sits below it: geometry raises its ``InputError``);
(d) ``vtgrasp_cli`` imports stage modules, ``stages.errors``, ``stages.resources``,
    ``stages.config``, ``stages.quiet`` and ``stages.threads`` only, never a part package;
(e) nothing in ``stages`` imports ``vtgrasp_cli``.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ROOTS = ("stages", "vtgrasp_cli")

SHARED_LEAVES = frozenset(
    {
        "stages",
        "stages.errors",
        "stages.resources",
        "stages.config",
        "stages.quiet",
        "stages.threads",
    }
)
"""Top-level ``stages`` modules that are not stages: the package itself, the exception tree, the
data resolver, a small config module (where one exists), the banner-free PyBullet import and the
one-compute-thread setting."""
BELOW_GEOMETRY = frozenset({"stages.errors"})
"""What ``stages.geometry`` may import from ``stages``: the exception tree only."""
NO_PLANNING_OR_PERCEPTION = frozenset({"stages.models", "stages.control", "stages.sim"})
PLANNING_AND_PERCEPTION = frozenset({"stages.planning", "stages.perception"})


@dataclass(frozen=True)
class Layout:
    """The module tree: dotted names of every module, the stage modules and the part packages."""

    modules: frozenset[str]
    stage_modules: frozenset[str]
    part_packages: frozenset[str]

    def part_of(self, module: str) -> str | None:
        """The part package (``stages.<pkg>``) ``module`` belongs to, or None."""
        parts = module.split(".")
        head = ".".join(parts[:2])
        return head if parts[0] == "stages" and head in self.part_packages else None

    def is_stage_module(self, module: str) -> bool:
        return any(module == s or module.startswith(s + ".") for s in self.stage_modules)


def module_name(path: Path, repo: Path = REPO) -> tuple[str, bool]:
    """Dotted name of a ``.py`` file under ``repo`` and whether it is a package ``__init__``."""
    parts = list(path.relative_to(repo).with_suffix("").parts)
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def source_files(repo: Path = REPO) -> list[Path]:
    return sorted(f for root in ROOTS for f in (repo / root).rglob("*.py"))


def read_layout(repo: Path = REPO) -> Layout:
    modules = frozenset(module_name(f, repo)[0] for f in source_files(repo))
    stages = repo / "stages"
    stage_modules = frozenset(
        f"stages.{f.stem}"
        for f in stages.glob("*.py")
        if f.stem != "__init__" and f"stages.{f.stem}" not in SHARED_LEAVES
    )
    part_packages = frozenset(
        f"stages.{d.name}" for d in stages.iterdir() if (d / "__init__.py").is_file()
    )
    return Layout(modules, stage_modules, part_packages)


def imported_modules(source: str, module: str, is_package: bool, layout: Layout) -> list[str]:
    """Every module ``source`` (the text of ``module``) imports, absolute dotted names.

    ``from a import b`` counts as ``a.b`` where that is a module of the tree, else as ``a``;
    relative imports are resolved against ``module``; ``importlib.import_module("x")`` and
    ``__import__("x")`` with a literal name count as ``x``.
    """
    found: list[str] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                package = module.split(".") if is_package else module.split(".")[:-1]
                package = package[: len(package) - (node.level - 1)]
                base = ".".join(package + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            for alias in node.names:
                candidate = f"{base}.{alias.name}"
                found.append(candidate if candidate in layout.modules else base)
        elif isinstance(node, ast.Call) and node.args:
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            first = node.args[0]
            if name in ("import_module", "__import__") and isinstance(first, ast.Constant):
                if isinstance(first.value, str):
                    found.append(first.value)
    return found


def broken_rules(importer: str, imported: str, layout: Layout) -> list[str]:
    """The rules (a)-(e) that ``importer`` importing ``imported`` breaks."""
    if not (imported == "stages" or imported.startswith(("stages.", "vtgrasp_cli"))):
        return []
    broken = []
    source_part, target_part = layout.part_of(importer), layout.part_of(imported)
    if source_part in NO_PLANNING_OR_PERCEPTION and target_part in PLANNING_AND_PERCEPTION:
        broken.append("a")
    if source_part is not None and layout.is_stage_module(imported):
        broken.append("b")
    if (
        source_part == "stages.geometry"
        and imported.split(".")[0] == "stages"
        and target_part != "stages.geometry"
        and imported not in BELOW_GEOMETRY
    ):
        broken.append("c")
    if importer.split(".")[0] == "vtgrasp_cli" and target_part is not None:
        broken.append("d")
    if importer.split(".")[0] == "stages" and imported.split(".")[0] == "vtgrasp_cli":
        broken.append("e")
    return broken


def check_source(source: str, module: str, is_package: bool, layout: Layout, where: str):
    """``where: imported module (rule x)`` for every wrong-way import of one module's source."""
    lines = []
    for imported in imported_modules(source, module, is_package, layout):
        for rule in broken_rules(module, imported, layout):
            lines.append(f"{where}: {imported} (rule {rule})")
    return sorted(set(lines))


def check_tree(repo: Path = REPO) -> tuple[int, list[str]]:
    """(modules read, wrong-way imports) of the whole tree."""
    layout = read_layout(repo)
    files = source_files(repo)
    lines = []
    for path in files:
        module, is_package = module_name(path, repo)
        where = str(path.relative_to(repo))
        lines.extend(check_source(path.read_text(), module, is_package, layout, where))
    return len(files), lines


@pytest.fixture(scope="module")
def layout() -> Layout:
    return read_layout()


def test_the_layout_is_read(layout):
    assert {"stages.geometry", "stages.planning", "stages.sim", "stages.models"} <= (
        layout.part_packages
    )
    assert {"stages.collect", "stages.execute", "stages.plan_contact"} <= layout.stage_modules
    assert not layout.stage_modules & SHARED_LEAVES
    assert "stages.geometry.sdf" in layout.modules and "vtgrasp_cli.app" in layout.modules


def test_no_import_points_the_wrong_way():
    read, lines = check_tree()
    assert read > 60  # the whole tree was read, not a stray folder
    assert not lines, (
        f"{len(lines)} wrong-way imports (file: imported module (rule)):\n" + "\n".join(lines)
    )


PLANTED_GEOMETRY = """
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from stages.errors import InputError
from stages.geometry import rigid
from . import interpolation
from .sdf import MeshSDF

if TYPE_CHECKING:
    from stages.sim.world import World


def lazy():
    import importlib

    from stages import collect
    from ..planning import contact

    return importlib.import_module("stages.objects.registry")
"""


def test_the_checker_catches_planted_violations_in_geometry(layout):
    lines = check_source(PLANTED_GEOMETRY, "stages.geometry.fake", False, layout, "fake.py")
    assert lines == [
        "fake.py: stages.collect (rule b)",
        "fake.py: stages.collect (rule c)",
        "fake.py: stages.objects.registry (rule c)",
        "fake.py: stages.planning.contact (rule c)",
        "fake.py: stages.sim.world (rule c)",
    ]


def test_the_checker_catches_planted_violations_below_and_in_the_cli(layout):
    part = "from stages.perception.voxels import INNER_DIM\nfrom stages import plan_preshape\n"
    assert check_source(part, "stages.sim.fake", False, layout, "sim.py") == [
        "sim.py: stages.perception.voxels (rule a)",
        "sim.py: stages.plan_preshape (rule b)",
    ]
    # sideways within a floor and planning -> perception are not the checker's business
    sideways = "from stages.perception.voxels import INNER_DIM\nfrom stages.models import mdn\n"
    assert check_source(sideways, "stages.planning.fake", False, layout, "p.py") == []
    cli = (
        "import typer\nfrom stages import collect, errors\nfrom stages.resources import data_path\n"
        "def run():\n    import stages.robot.joints\n    from stages.io.atomic import write_text\n"
    )
    assert check_source(cli, "vtgrasp_cli.fake", False, layout, "cli.py") == [
        "cli.py: stages.io.atomic (rule d)",
        "cli.py: stages.robot.joints (rule d)",
    ]
    upward = "from vtgrasp_cli.app import app\n"
    assert check_source(upward, "stages.io", True, layout, "io.py") == [
        "io.py: vtgrasp_cli.app (rule e)"
    ]
