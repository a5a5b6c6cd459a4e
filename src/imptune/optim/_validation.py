"""Argument checks shared by the optimizers.

Every check raises :class:`ValueError` naming the offending parameter and the range
it may take, so that a bad configuration fails at construction time with a message
that says how to fix it.
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Any

import numpy as np

__all__ = ["check_bool", "check_int", "check_real"]


def check_int(name: str, value: Any, *, minimum: int, maximum: int | None = None) -> int:
    """Return ``value`` as an ``int`` after checking ``minimum <= value <= maximum``.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : Any
        Value to check; booleans and non-integral numbers are rejected.
    minimum : int
        Smallest allowed value.
    maximum : int, optional
        Largest allowed value (unbounded when omitted).

    Returns
    -------
    int
        The validated value.

    Raises
    ------
    ValueError
        If ``value`` is not an integer in the allowed range.
    """
    allowed = f"[{minimum}, {'inf' if maximum is None else maximum}]"
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise ValueError(f"{name} must be an integer in {allowed}, got {value!r}")
    value = int(value)
    if value < minimum or (maximum is not None and value > maximum):
        raise ValueError(f"{name} must be an integer in {allowed}, got {value}")
    return value


def check_real(
    name: str,
    value: Any,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """Return ``value`` as a finite ``float`` inside the interval ``low .. high``.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : Any
        Value to check; booleans are rejected.
    low, high : float
        Interval ends.
    low_open, high_open : bool
        Whether the corresponding end is excluded.

    Returns
    -------
    float
        The validated value.

    Raises
    ------
    ValueError
        If ``value`` is not a finite real number in the interval.
    """
    allowed = f"{'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name} must be a real number in {allowed}, got {value!r}")
    value = float(value)
    if (
        not math.isfinite(value)
        or value < low
        or value > high
        or (low_open and value == low)
        or (high_open and value == high)
    ):
        raise ValueError(f"{name} must be a finite real number in {allowed}, got {value}")
    return value


def check_bool(name: str, value: Any) -> bool:
    """Return ``value`` if it is a ``bool`` (numpy booleans included).

    Raises
    ------
    ValueError
        If ``value`` is not a boolean.
    """
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise ValueError(f"{name} must be True or False, got {value!r}")
