"""Small helpers shared by every layer of :mod:`comparison`: JSON cleaning, the printed form
of a measured value with its error, and fresh seeds.

>>> format_value_error(0.74698, 0.00008)
'0.746980 +- 0.000080'
>>> format_value_error(1.536, 0.008)
'1.5360 +- 0.0080'
>>> format_value_error(0.9074, None)
'0.907'
>>> format_value_error(11.99999999999982, 7.7e-13)
'12.000000 +- < 1e-06'
>>> json_ready({"a": float("nan"), "b": (1, 2.5)})
{'a': None, 'b': [1, 2.5]}
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["format_value_error", "fresh_seed", "json_ready"]


def json_ready(value: Any) -> Any:
    """``value`` with numpy scalars and arrays made Python, non-finite floats made None.

    Recursive through dicts, lists and tuples; the result always passes
    ``json.dumps(..., allow_nan=False)``.
    """
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return [json_ready(v) for v in value.tolist()]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


def format_value_error(value: Any, error: Any = None, *, digits: int = 3) -> str:
    """``value +- error`` with the error to two significant figures and the value to match.

    Without a usable error (None, zero, not finite) the value alone, to ``digits``
    decimals; a missing or non-finite value prints ``n/a``.  At most six decimals: an
    error below 1e-6 (a fit pinned at a search bound) prints as ``< 1e-06``.
    """
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    if error is None or not math.isfinite(error) or not error > 0:
        return f"{value:.{digits}f}"
    decimals = max(0, 1 - math.floor(math.log10(error)))
    if decimals > 6:
        return f"{value:.6f} +- < 1e-06"
    return f"{value:.{decimals}f} +- {error:.{decimals}f}"


def fresh_seed() -> int:
    """A new root seed from the operating system's entropy, in ``[0, 2**63)`` (recorded by
    the caller with its output, so that the run can be repeated)."""
    return int(np.random.SeedSequence().entropy % 2**63)
