"""numpy values to plain Python for JSON and YAML files (run configs, summaries, cache keys)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["plain", "json_default"]


def plain(value: Any) -> Any:
    """A JSON- and YAML-safe copy: numpy arrays -> lists, numpy scalars -> Python numbers, tuples -> lists,
    mappings -> dicts with string keys; anything else is returned as it is."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    return value


def json_default(value: Any) -> Any:
    """``json.dumps(..., default=json_default)``: numpy values as :func:`plain` makes them, anything else
    that JSON cannot hold (a callable gain, a path) as its ``repr``."""
    out = plain(value)
    return repr(value) if out is value else out
