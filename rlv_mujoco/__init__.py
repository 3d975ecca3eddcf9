"""rlv-mujoco: landing-leg design for reusable launch vehicles.

    from rlv_mujoco import load_config, geometry, simulate

The three are imported when first asked for: importing a light module of the package (the CLI,
the worker start-up of rlv_mujoco.parallel) does not load MuJoCo and scipy first. ``geometry``
and ``simulate`` take a Config or the path of a TOML config.

``rlv_mujoco.geometry`` is the function, in whatever order things are imported: Python binds a
submodule to its package's attribute when the submodule is first imported, which would make it
the module ``rlv_mujoco/geometry.py`` as soon as anything imported that (``rlv_mujoco.landing``
does); the package's class keeps the function there. The module itself is
``importlib.import_module("rlv_mujoco.geometry")``, or ``from rlv_mujoco.geometry import ...``.
"""

import functools
import importlib
import sys
import types

_API = {"load_config": ".config", "geometry": ".geometry", "simulate": ".landing"}

__all__ = ["load_config", "geometry", "simulate"]
from ._version import __version__  # noqa: E402  (re-exported)


_landing_simulate = None  # rlv_mujoco.landing.simulate, once asked for


def _simulate(cfg, condition, **options):
    return _landing_simulate(cfg, condition, **options)  # it loads a config's path itself


def _api(name: str):
    global _landing_simulate
    if name == "simulate":
        # The one import inside a function here: MuJoCo and scipy load when the API is first
        # asked for, not with every submodule of the package (see the docstring).
        from .landing import simulate

        _landing_simulate = simulate
        functools.update_wrapper(_simulate, simulate)
        _simulate.__module__ = __name__  # pickled by name, as rlv_mujoco.simulate
        _simulate.__doc__ = (simulate.__doc__ or "") + "\n    ``cfg`` may also be the path of a TOML config (loaded).\n"
        return _simulate
    return getattr(importlib.import_module(_API[name], __name__), name)


def __getattr__(name: str):
    if name in _API:
        value = _api(name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_API))


class _Package(types.ModuleType):
    """The package module: the import system's binding of a submodule named like an API
    function (``geometry``) does not replace the function."""

    def __setattr__(self, name: str, value) -> None:
        if name in _API and isinstance(value, types.ModuleType):
            return  # the submodule stays in sys.modules; the attribute is the function
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
