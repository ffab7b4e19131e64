"""Plain JSON values of armcap's records: NaN and infinities as None, tuples as lists.

``json.dumps`` writes a NaN as ``NaN``, which is not JSON and which other readers (a
browser, ``jq``) refuse; every ``--json`` summary and result file goes through this.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ["jsonable"]


def jsonable(value: Any) -> Any:
    """``value`` with every non-finite float (at any depth of dicts, lists and tuples)
    replaced by None, tuples turned into lists, numpy scalars into Python numbers."""
    if hasattr(value, "item") and getattr(value, "shape", None) == ():  # a numpy scalar
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value
