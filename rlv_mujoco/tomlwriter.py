"""Write TOML values (tomllib only reads): keys, numbers, strings, lists and inline tables.

Floats are written in the shortest form that reads back to the same float (3.5e6, 0.007854), so
a config written here loads to the same values (and the same digest). Callers that want rounded
numbers round them first (:func:`rlv_mujoco.conditions.conditions_to_toml` does).
"""

from __future__ import annotations

import json
import math
import re
from typing import Any, Mapping

from .errors import RlvError

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def format_number(value: float) -> str:
    """The shortest text that reads back to the same number: 0.05, 2e8, 4294967295, 1e-3 -> 0.001."""
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    for digits in range(6, 18):
        text = f"{value:.{digits}g}"
        if float(text) == value:
            break
    return text.replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


def toml_key(key: str) -> str:
    """A bare key when TOML allows one, else a quoted one."""
    return key if _BARE_KEY.match(key) else json.dumps(key)


def toml_value(where: str, value: Any) -> str:
    """A number, boolean, string or list of them; ``where`` names it in the error."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise RlvError(f"{where}: cannot write a non-finite number {value} to TOML")
        text = format_number(value)
        return text if any(c in text for c in ".en") else text + ".0"  # stays a float in TOML
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(f"{where}[{i}]", v) for i, v in enumerate(value)) + "]"
    raise RlvError(f"{where}: cannot write {type(value).__name__} to TOML (numbers and strings only)")


def toml_inline(where: str, value: Any) -> str:
    """Like :func:`toml_value`, and a table (a mapping) as an inline table ``{ a = 1, b = "x" }``."""
    if isinstance(value, Mapping):
        items = ", ".join(f"{toml_key(k)} = {toml_inline(f'{where}.{k}', v)}" for k, v in value.items())
        return "{ " + items + " }" if items else "{}"
    if isinstance(value, (list, tuple)) and any(isinstance(v, Mapping) for v in value):
        return "[" + ", ".join(toml_inline(f"{where}[{i}]", v) for i, v in enumerate(value)) + "]"
    return toml_value(where, value)
