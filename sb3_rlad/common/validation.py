"""Checks of user-given numbers, shared by the constructors that refuse bad input."""

import itertools
import math
import numbers
from collections.abc import Sequence
from typing import TypeGuard


def is_finite_number(value: object) -> TypeGuard[float]:
    """:return: Whether ``value`` is a finite real number (a bool, a string or None is not)"""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def is_share(value: object, zero_allowed: bool = True) -> TypeGuard[float]:
    """:return: Whether ``value`` is a finite real number in [0, 1], or in (0, 1] where ``zero_allowed`` is False"""
    return is_finite_number(value) and (value >= 0 if zero_allowed else value > 0) and value <= 1


def is_whole_number(value: object, minimum: int) -> TypeGuard[int]:
    """:return: Whether ``value`` is a whole number >= ``minimum`` (a bool is not)"""
    return isinstance(value, int) and not isinstance(value, bool) and value >= minimum


def check_sizes(**sizes: object) -> None:
    """
    :param sizes: Sizes by name: whole numbers, or sequences of them (the widths of a network's hidden layers)
    :raise ValueError: For a size that is not a whole number >= 1
    """
    for name, value in sizes.items():
        if isinstance(value, (tuple, list)):
            if not all(is_whole_number(width, 1) for width in value):
                raise ValueError(f"{name} must hold whole numbers >= 1 (layer widths), got {value!r}")
        elif not is_whole_number(value, 1):
            raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")


def mlp_parameters(sizes: Sequence[int]) -> int:
    """
    :param sizes: The widths of a fully connected network's layers, its inputs first and its outputs last
    :return: How many weights and biases it holds
    """
    return sum((fan_in + 1) * fan_out for fan_in, fan_out in itertools.pairwise(sizes))
