"""The package's layout (docs/architecture.md): its floors, written once here, bottom up. A module
imports only from its own floor or below; there is no import cycle, counting the imports made
inside functions; the only imports inside functions are the optional ones listed; no module is
over 700 lines and no function over 80 without its reason in docs/architecture.md."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "rlv_mujoco"

#: The floors, bottom up (docs/architecture.md). A module is matched by its dotted name or the
#: longest prefix listed ("rlv_mujoco.doe" covers rlv_mujoco.doe.store).
FLOORS: list[tuple[str, ...]] = [
    ("_version", "errors", "numeric", "progress", "tomlwriter", "resources"),
    ("config", "configdoc"),
    ("geometry", "forces", "terrain", "stability"),
    ("responses", "display"),
    ("vehicle",),
    ("landing_result", "touchdown", "native_mapping", "callback_laws", "compiled_laws", "_laws"),
    ("callback_model", "native_model"),
    ("landing",),
    ("parallel", "execution", "record", "timeseries", "conditions", "droptest", "doe", "surrogate"),
    ("optim", "robust"),
    ("figures",),
    ("study.results", "study.directory", "study.steps", "study.fit", "study.robust", "study.report",
     "study.pipeline", "study"),
    ("cli",),
]
#: Within the study package the order is stricter: each imports only those before it.
STUDY_ORDER = ("results", "directory", "steps", "fit", "robust", "report", "pipeline")
#: Imports allowed inside a function: optional dependencies, imported where they are used.
OPTIONAL_INSIDE = {"dask", "distributed", "rerun", "pyarrow"}
#: The package root gives ``simulate`` on first use (PEP 562), so that ``import rlv_mujoco`` loads
#: no MuJoCo: its one import inside a function.
LAZY_API = ("rlv_mujoco", "rlv_mujoco.landing")


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _floor(module: str) -> int:
    if module == "rlv_mujoco":  # the package's API (load_config, geometry, simulate): above all
        return len(FLOORS)
    name = module.removeprefix("rlv_mujoco.")
    best, floor = -1, None
    for level, names in enumerate(FLOORS):
        for entry in names:
            if (name == entry or name.startswith(entry + ".")) and len(entry) > best:
                best, floor = len(entry), level
    if floor is None:
        raise AssertionError(f"{module}: on no floor of tests/test_architecture.py (add it there and to "
                             "docs/architecture.md)")
    return floor


def _imports(module: str) -> list[tuple[str, int, bool]]:
    """(imported module, line, inside a function) of every import in ``module``, relative ones
    resolved; ``from X import name`` counts as X.name when that is a module of the package."""
    path = MODULES[module]
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []

    def visit(node, inside: bool, type_only: bool):
        for child in ast.iter_child_nodes(node):
            in_function = inside or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            guarded = type_only or (isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test))
            if isinstance(child, ast.Import):
                out.extend((a.name, child.lineno, inside) for a in child.names if not guarded)
            elif isinstance(child, ast.ImportFrom) and not guarded:
                if child.level:
                    parts = package.split(".")[: len(package.split(".")) - child.level + 1]
                    base = ".".join(parts + ([child.module] if child.module else []))
                else:
                    base = child.module or ""
                for alias in child.names:
                    candidate = f"{base}.{alias.name}"
                    known = candidate in MODULES or candidate == "rlv_mujoco._laws"
                    out.append((candidate if known else base, child.lineno, inside))
            visit(child, in_function, guarded)

    visit(tree, False, False)
    return out


def _internal_edges() -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {}
    for module in MODULES:
        for target, _line, _inside in _imports(module):
            if target.startswith("rlv_mujoco") and target != module and (target in MODULES or target.endswith("_laws")):
                edges.setdefault(module, set()).add(target)
    return edges


def test_every_module_is_on_a_floor():
    for module in MODULES:
        if module != "rlv_mujoco":
            _floor(module)


def test_no_module_imports_a_floor_above_its_own():
    wrong = []
    for module in MODULES:
        for target, line, _inside in _imports(module):
            if target.startswith("rlv_mujoco.") and _floor(target) > _floor(module):
                wrong.append(f"{module}:{line} imports {target}")
    assert not wrong, "; ".join(wrong)


def test_the_study_package_imports_in_its_order():
    wrong = []
    for module in MODULES:
        if not module.startswith("rlv_mujoco.study."):
            continue
        own = STUDY_ORDER.index(module.rpartition(".")[2])
        for target, line, _inside in _imports(module):
            if target.startswith("rlv_mujoco.study.") and STUDY_ORDER.index(target.rpartition(".")[2]) >= own:
                wrong.append(f"{module}:{line} imports {target}")
    assert not wrong, "; ".join(wrong)


def test_no_import_cycle_counting_imports_inside_functions():
    edges = _internal_edges()
    state: dict[str, int] = {}
    cycle: list[str] = []

    def walk(node: str, path: list[str]) -> bool:
        state[node] = 1
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                cycle.extend(path[path.index(nxt):] + [nxt] if nxt in path else [node, nxt])
                return True
            if nxt not in state and walk(nxt, path + [nxt]):
                return True
        state[node] = 2
        return False

    for module in sorted(edges):
        if module not in state and walk(module, [module]):
            break
    assert not cycle, " -> ".join(cycle)


def test_imports_inside_functions_are_only_the_optional_ones():
    wrong = [f"{module}:{line} imports {target}" for module in MODULES
             for target, line, inside in _imports(module)
             if inside and target.split(".")[0] not in OPTIONAL_INSIDE and (module, target) != LAZY_API]
    assert not wrong, "; ".join(wrong)


def _documented_long_functions() -> set[str]:
    text = (ROOT / "docs" / "architecture.md").read_text()
    return {line.split("`")[1] for line in text.splitlines() if line.startswith("- `") and "lines" in line}


@pytest.mark.parametrize("limit", [700])
def test_no_module_over_700_lines_nor_function_over_80_without_a_reason(limit):
    documented = _documented_long_functions()
    wrong = []
    for module in MODULES:
        path = MODULES[module]
        lines = len(path.read_text().splitlines())
        if lines > limit:
            wrong.append(f"{path.relative_to(ROOT)}: {lines} lines")
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > 80 and f"{module}.{node.name}" not in documented:
                    wrong.append(f"{module}.{node.name}: {length} lines")
    assert not wrong, "; ".join(wrong)


def test_the_checks_would_catch_an_upward_import_and_a_cycle(tmp_path):
    """The rules bite: a figure module importing the study, and a study module importing back."""
    fake = dict(MODULES)
    figures = tmp_path / "figures.py"
    figures.write_text("from .study.results import FULL\n")
    results = tmp_path / "results.py"
    results.write_text("def f():\n    from ..figures import plot_landing\n")
    fake["rlv_mujoco.figures"], fake["rlv_mujoco.study.results"] = figures, results
    globals()["MODULES"] = fake
    try:
        with pytest.raises(AssertionError, match="figures:1 imports rlv_mujoco.study.results"):
            test_no_module_imports_a_floor_above_its_own()
        with pytest.raises(AssertionError, match="rlv_mujoco.study.results.*rlv_mujoco.figures|rlv_mujoco.figures.*rlv_mujoco.study.results"):
            test_no_import_cycle_counting_imports_inside_functions()
        with pytest.raises(AssertionError, match="results:2 imports rlv_mujoco.figures"):
            test_imports_inside_functions_are_only_the_optional_ones()
    finally:
        globals()["MODULES"] = MODULES
