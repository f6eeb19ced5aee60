"""Tests of the import structure of src/ismo: no cycles, arrows one way (docs/api.md).

The graph is built from the source (AST), not by importing: every ``import ismo...`` and
``from ismo... import ...`` at module level *and inside functions* is an edge; imports
under ``if TYPE_CHECKING:`` are not (they never run). Importing ``ismo.a.b`` from outside
the package ``ismo.a`` also runs ``ismo/a/__init__.py``, so that is an edge too. The
top-level ``ismo/__init__.py`` is the façade: Python runs it before any submodule, it may
import everything, and only the command line may import it.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

#: The layers, lowest first. A module may import from its own layer and the layers below
#: it, never from a layer above (docs/api.md, "Layout and import rule"). Entries are
#: module or package names; a package entry covers everything inside it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("ismo.errors",),
    ("ismo._validation", "ismo._types", "ismo._timegrid"),
    ("ismo.model",),
    ("ismo.observers",),
    ("ismo.design",),
    ("ismo.contact", "ismo.localization", "ismo.detection", "ismo.metrics", "ismo.plotting"),
    ("ismo.sim",),
    ("ismo.io",),
    ("ismo.identification",),
    ("ismo.reproduce", "ismo.batch"),
    ("ismo",),
    ("ismo.cli", "ismo.__main__", "ismo.identification.cli", "ismo.localization.cli"),
)


def _modules() -> dict[str, Path]:
    """Every module of src/ismo by dotted name (a package by its own name)."""
    out = {}
    for path in (SRC / "ismo").rglob("*.py"):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST, modules: dict[str, Path]) -> set[str]:
    """Modules of ismo imported anywhere in ``tree`` except under ``if TYPE_CHECKING``."""
    found: set[str] = set()
    stack: list[ast.AST] = [tree]
    while stack:
        node = stack.pop()
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                stack.extend(child.orelse)
                continue
            if isinstance(child, ast.Import):
                found.update(a.name for a in child.names if a.name.split(".")[0] == "ismo")
            elif isinstance(child, ast.ImportFrom) and child.level == 0 and child.module:
                if child.module.split(".")[0] == "ismo":
                    for alias in child.names:
                        sub = f"{child.module}.{alias.name}"
                        found.add(sub if sub in modules else child.module)
            stack.append(child)
    return found


def import_graph() -> dict[str, set[str]]:
    """Importer -> imported modules of src/ismo, with the implied package ``__init__`` edges."""
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        direct = _imports(ast.parse(path.read_text(encoding="utf-8")), modules)
        edges = set()
        for target in direct:
            edges.add(target)
            parts = target.split(".")
            for k in range(2, len(parts)):  # ismo.a of ismo.a.b (not the façade 'ismo')
                package = ".".join(parts[:k])
                if not (name == package or name.startswith(package + ".")):
                    edges.add(package)
        edges.discard(name)
        graph[name] = {e for e in edges if e in modules}
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def layer_of(module: str) -> int:
    """Index in :data:`LAYERS` of the longest entry covering ``module``."""
    best, best_len = -1, -1
    for rank, entries in enumerate(LAYERS):
        for entry in entries:
            covers = module == entry or (entry != "ismo" and module.startswith(entry + "."))
            if covers and len(entry) > best_len:
                best, best_len = rank, len(entry)
    if best < 0:
        raise AssertionError(
            f"{module} is in no layer of tests/test_imports.py; add it to LAYERS (and to the "
            "import rule in docs/api.md)."
        )
    return best


def test_the_graph_sees_function_level_imports_and_skips_type_checking() -> None:
    graph = import_graph()
    assert "ismo.reproduce" in graph["ismo.cli"]  # imported inside a function only
    assert "ismo.model.robot" not in graph["ismo.observers.gains"]  # TYPE_CHECKING only
    assert "ismo.observers" in graph["ismo.design.lyapunov"]  # implied package __init__


def test_a_made_up_cycle_is_found() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert find_cycles(graph) == [["a", "b", "c"]]


def test_no_import_cycles() -> None:
    cycles = find_cycles(import_graph())
    assert cycles == [], f"import cycles between modules of src/ismo: {cycles}"


def test_imports_point_down_the_layers() -> None:
    upward = sorted(
        f"{a} (layer {layer_of(a)}) imports {b} (layer {layer_of(b)})"
        for a, targets in import_graph().items()
        for b in targets
        if layer_of(b) > layer_of(a)
    )
    assert upward == [], "imports against the layer order:\n" + "\n".join(upward)


def test_every_module_is_in_a_layer() -> None:
    ranks = {name: layer_of(name) for name in import_graph()}
    assert ranks["ismo.errors"] == 0
    assert ranks["ismo.cli"] == len(LAYERS) - 1
    assert ranks["ismo.observers.gains"] < ranks["ismo.design.rule"] < ranks["ismo"]


#: Modules ``import ismo`` must not load: imported where first needed (issue 12). The
#: first five are the issue's; scipy.linalg/scipy.signal keep ``import ismo`` within 1.5×
#: of ``import pinocchio`` (tests/benchmarks/bench_import.py); pyarrow is needed only by
#: the CSV reader and writer.
LAZY = (
    "scipy.optimize",
    "scipy.stats",
    "numba",
    "matplotlib",
    "mujoco",
    "scipy.linalg",
    "pyarrow",
)


def test_import_ismo_loads_no_heavy_module() -> None:
    code = (
        "import sys, ismo\n"
        f"print(','.join(m for m in {LAZY!r} if m in sys.modules))\n"
        "ismo.compute_bounds(ismo.Robot.paper_arm(), samples=8)\n"
        "print('scipy.optimize' in sys.modules)"
    )
    env = {**os.environ, "PYTHONPATH": str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env
    ).stdout.split("\n")
    assert out[0] == "", f"`import ismo` loaded {out[0]}; import them inside the functions"
    assert out[1] == "True"  # and they are loaded when first needed
