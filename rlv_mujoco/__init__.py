"""rlv-mujoco: landing-leg design for reusable launch vehicles.

    from rlv_mujoco import load_config, geometry, simulate

The three are imported when first asked for: importing a light module of the package (the CLI,
the worker start-up of rlv_mujoco.parallel) does not load MuJoCo and scipy first.
"""

import importlib

_API = {"load_config": ".config", "geometry": ".geometry", "simulate": ".landing"}

__all__ = ["load_config", "geometry", "simulate"]
__version__ = "0.1.0"


def __getattr__(name: str):
    if name in _API:
        value = getattr(importlib.import_module(_API[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_API))
