"""The needle modules import each other in one direction only.

``skillplan.needle`` gathers ``skillplan._needle_game`` (the game) and
``skillplan._needle_plan`` (skills and planning, built on the game); neither of the two
imports ``skillplan.needle``, at module level or inside a function.
"""

import ast
import pathlib
import pkgutil
import subprocess
import sys

import skillplan

PACKAGE = pathlib.Path(skillplan.__file__).resolve().parent
NEEDLE = {"needle", "_needle_game", "_needle_plan"}
# Every module of the package, the native one included, and its __init__.
MODULES = {m.name for m in pkgutil.iter_modules([str(PACKAGE)])} | {"__init__"}


def _imports(module: str):
    """The package modules ``module`` imports, anywhere in its source."""
    tree = ast.parse((PACKAGE / f"{module}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                out.add(node.module.split(".")[0])
            else:  # from . import a, b: modules, or names of the package's __init__
                out.update(a.name if a.name in MODULES else "__init__" for a in node.names)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("skillplan."):
                    out.add(a.name.split(".")[1])
    return out & MODULES


def test_no_import_cycle_through_the_needle_modules():
    graph = {m: _imports(m) for m in (p.stem for p in PACKAGE.glob("*.py"))}

    def reaches(start, goal):
        seen, todo = set(), [start]
        while todo:
            m = todo.pop()
            for n in graph.get(m, ()):
                if n == goal:
                    return True
                if n not in seen:
                    seen.add(n)
                    todo.append(n)
        return False

    for m in sorted(NEEDLE):
        assert not reaches(m, m), f"skillplan.{m} is on an import cycle"
    assert "needle" not in graph["_needle_game"] | graph["_needle_plan"]
    assert "_needle_plan" not in graph["_needle_game"]


def test_needle_plan_imports_without_the_needle_module():
    # A fresh interpreter with an empty `skillplan` package (its __init__ imports
    # `needle`): importing `_needle_plan` must not pull `skillplan.needle` in.
    code = f"""
import sys, types
pkg = types.ModuleType("skillplan")
pkg.__path__ = [{str(PACKAGE)!r}]
sys.modules["skillplan"] = pkg
import skillplan._needle_plan
assert "skillplan._needle_game" in sys.modules
assert "skillplan.needle" not in sys.modules, "skillplan._needle_plan imported skillplan.needle"
import skillplan.needle as n
assert n.plan is skillplan._needle_plan.plan and n.Level is skillplan._needle_game.Level
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
