"""Input checks shared by the planner's closed-form laws."""

from __future__ import annotations

import math
import numbers

from models.errors import InputError


def real(name: str, value: object) -> float:
    """``value`` as a finite float, or InputError naming ``name`` (booleans are not numbers here)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"{name} = {value!r} is not a real number; a finite real number is required")
    x = float(value)
    if not math.isfinite(x):
        raise InputError(f"{name} = {x!r} is not finite; a finite real number is required")
    return x
