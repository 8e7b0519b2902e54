"""Imports flow one way: no cycle among the modules of centroid_gym and centroid_envs,
the library never imports the environment suite, and only the applications on top
import the experiments package.

What counts as an edge ``A -> B``: an ``import`` or ``from ... import`` statement that
runs when ``A`` is imported, i.e. at module level, including under a top-level ``if`` or
``try``, but not under ``if TYPE_CHECKING:`` and not inside a function or class body
(those run at call time, once every module is loaded). ``from P import name`` is an edge
to the submodule ``P.name`` when there is one, else to ``P``. Importing ``a.b.c`` also
runs the packages ``a`` and ``a.b`` (their ``__init__``), so those are edges too, except
for the packages the importer itself belongs to (they are initialised already). The
graph must be acyclic counting the module-level edges (what runs on import), and also
counting every import, function-level ones too, but for the call-time cycles listed in
``CALL_TIME_CYCLES``; the layering rules are checked on every import.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"centroid_gym": ROOT / "centroid_gym", "centroid_envs": ROOT / "envs" / "centroid_envs"}
#: The applications on top of the library: they may import the suite and the experiments.
APPLICATIONS = {"centroid_gym.cli"}
#: Call-time imports that close a cycle and are tolerated (none: ``plan`` sits in
#: ``planner``, above both ``planning`` and ``lp``). An edge listed here hides only it.
CALL_TIME_CYCLES: set[tuple[str, str]] = set()
#: The one-release aliases of the old module paths (they re-export the experiments).
ALIASES = {"centroid_gym.scenarios", "centroid_gym.sweep"}


def _modules() -> dict[str, Path]:
    found = {}
    for top, folder in PACKAGES.items():
        for path in folder.rglob("*.py"):
            parts = [top, *path.relative_to(folder).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.Module, *, module_level: bool) -> list[ast.Import | ast.ImportFrom]:
    """The import statements of a module: those that run on import (``module_level``),
    or every one."""
    if not module_level:
        return [n for n in ast.walk(tree) if isinstance(n, ast.Import | ast.ImportFrom)]
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.Import | ast.ImportFrom):
                found.append(node)
            elif isinstance(node, ast.If):
                if not _is_type_checking(node.test):
                    visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                for block in (node.body, node.orelse, node.finalbody, *(h.body for h in node.handlers)):
                    visit(block)
            elif isinstance(node, ast.With):
                visit(node.body)

    visit(tree.body)
    return found


def _targets(importer: str, node: ast.Import | ast.ImportFrom, known: set[str]) -> set[str]:
    """The modules of ``known`` that ``node``, in module ``importer``, runs."""
    if isinstance(node, ast.Import):
        names = [alias.name for alias in node.names]
    else:
        base = node.module or ""
        if node.level:  # relative: from the importer's package
            is_package = importer in known and _modules()[importer].name == "__init__.py"
            package = importer.split(".") if is_package else importer.split(".")[:-1]
            package = package[: len(package) - (node.level - 1)]
            base = ".".join([*package, base] if base else package)
        names = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
    out = set()
    for name in names:
        parts = name.split(".")
        for i in range(1, len(parts) + 1):
            prefix = ".".join(parts[:i])
            if prefix in known and prefix != importer and not importer.startswith(prefix + "."):
                out.add(prefix)
    return out


def import_graph(*, module_level: bool = True) -> dict[str, set[str]]:
    """``{module: modules it imports}`` over both packages (see the module docstring)."""
    modules = _modules()
    known = set(modules)
    graph = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        nodes = _imports(tree, module_level=module_level)
        graph[name] = set().union(*(_targets(name, n, known) for n in nodes))
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as ``[a, b, ..., a]``, or ``None``."""
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state and (cycle := visit(nxt)) is not None:
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)) is not None:
            return cycle
    return None


def test_the_cycle_finder_finds_cycles_and_the_parser_finds_the_imports():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set(), "d": {"a", "c"}}) is None
    graph = import_graph()
    assert len(graph) > 40 and sum(map(len, graph.values())) > 100
    # A plain, a "from" and a relative-free cross-package import, and a package edge.
    assert "centroid_gym._checks" in graph["centroid_gym.behavior"]
    assert "centroid_gym.recorder" in graph["centroid_gym.distributed"]
    assert {"centroid_gym", "centroid_gym.mdp"} <= graph["centroid_envs.checks"]
    # Function-level and TYPE_CHECKING imports are no edges: behavior plans only when called.
    assert "centroid_gym.planning" not in graph["centroid_gym.behavior"]
    assert "centroid_gym.planning" in import_graph(module_level=False)["centroid_gym.behavior"]


def test_no_import_cycle_in_the_library_and_the_environment_suite():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)
    # Nor through the imports made at call time (serial and parallel collection used to
    # import each other that way), but for the known pairs below.
    graph = import_graph(module_level=False)
    for a, b in CALL_TIME_CYCLES:
        graph[a].discard(b)
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle through a function-level import: " + " -> ".join(cycle)


def test_the_library_never_imports_the_environment_suite():
    # Function-level imports included: the ids are string entry points (centroid_gym.registration).
    graph = import_graph(module_level=False)
    bad = sorted(
        (a, b)
        for a, targets in graph.items()
        if a.startswith("centroid_gym") and a not in APPLICATIONS
        for b in targets
        if b.split(".")[0] == "centroid_envs"
    )
    assert bad == []


def test_only_the_applications_import_the_experiments_package():
    graph = import_graph(module_level=False)
    bad = sorted(
        (a, b)
        for a, targets in graph.items()
        if not a.startswith("centroid_gym.experiments") and a not in APPLICATIONS | ALIASES
        for b in targets
        if b.startswith("centroid_gym.experiments")
    )
    assert bad == []
