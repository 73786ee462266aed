"""Checks of user-given numbers, shared by the constructors that refuse bad input."""

import math
import numbers
from typing import TypeGuard


def is_finite_number(value: object) -> TypeGuard[float]:
    """:return: Whether ``value`` is a finite real number (a bool, a string or None is not)"""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
