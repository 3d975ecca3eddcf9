"""The physics floors after the split of 2026-12-21: the two paths below the dispatch, the result
below both, and the names the callbacks had before (deprecated, still working)."""

import ast
import warnings
from pathlib import Path

import numpy as np
import pytest

import rlv_mujoco
from rlv_mujoco import compiled_laws, landing
from rlv_mujoco.config import load_config

from conftest import REFERENCE

PACKAGE = Path(rlv_mujoco.__file__).parent


def _imported(module: str) -> set[str]:
    """The rlv_mujoco modules a module imports, anywhere in it (relative imports resolved)."""
    tree = ast.parse((PACKAGE / f"{module}.py").read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            names.update([node.module] if node.module else [alias.name for alias in node.names])
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("rlv_mujoco."):
            names.add(node.module.split(".")[1])
    return names


def test_each_path_imports_neither_the_other_nor_the_dispatch():
    paths = {"callback_model", "callback_laws", "compiled_laws", "native_model", "native_mapping"}
    below = {"landing_result", "touchdown", "responses"}
    for module in paths | below:
        assert "landing" not in _imported(module), module
    assert not _imported("native_model") & {"callback_model", "callback_laws", "compiled_laws"}
    assert not _imported("native_mapping") & {"callback_model", "callback_laws", "compiled_laws", "native_model"}
    for module in ("callback_model", "callback_laws", "compiled_laws"):
        assert not _imported(module) & {"native_model", "native_mapping"}, module
    for module in below:
        assert not _imported(module) & paths, module
    assert {"callback_model", "native_model"} <= _imported("landing")


def test_the_old_names_warn_and_do_what_the_new_ones_do():
    cfg = load_config(REFERENCE, {"conditions.cond1.duration": 0.05})
    with pytest.warns(DeprecationWarning, match="compiled="):
        old = landing.simulate(cfg, "cond1", native=False, record=False, extend=False)
    new = landing.simulate(cfg, "cond1", compiled=False, record=False, extend=False)
    assert {k: v for k, v in old.to_dict().items() if k != "wall_time"} == \
        {k: v for k, v in new.to_dict().items() if k != "wall_time"}
    with pytest.warns(DeprecationWarning, match="load_compiled_laws"):
        landing.load_native_laws()
    assert compiled_laws._NativeStepper is compiled_laws._CompiledStepper
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        landing.load_compiled_laws()  # the new name is silent


def test_the_package_simulate_and_the_dispatch_are_the_same_landing():
    cfg = load_config(REFERENCE, {"conditions.cond1.duration": 0.05, "physics.model": "native"})
    direct = landing.simulate(cfg, "cond1", extend=False)
    package = rlv_mujoco.simulate(cfg, "cond1", extend=False)
    np.testing.assert_array_equal(direct.trajectory.stroke, package.trajectory.stroke)
    assert direct.a_max == package.a_max and direct.notes == package.notes
