"""JSON output that is JSON: non-finite numbers (∞, NaN) are written as ``null``.

Python's :func:`json.dumps` writes ``Infinity`` and ``NaN`` by default, which no other JSON
reader accepts; every JSON snapnav writes (``snapnav inspect --json``, ``summary.json`` of
``snapnav evaluate``) goes through :func:`dumps`, where such a value becomes ``null``.

>>> dumps({"magnitude": float("inf"), "ok": [1.5, float("nan")]})
'{"magnitude": null, "ok": [1.5, null]}'
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np


def finite(value: Any) -> Any:
    """``value`` with every non-finite float (also inside mappings and lists) replaced by None."""
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value


def dumps(value: Any, **kwargs: Any) -> str:
    """:func:`json.dumps` of :func:`finite` ``(value)``; never writes ``Infinity`` or ``NaN``."""
    return json.dumps(finite(value), allow_nan=False, **kwargs)
