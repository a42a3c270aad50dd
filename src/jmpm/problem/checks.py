"""The one vocabulary of input checks: `ConfigError` and the validators every value type uses.

A check names the field it refuses (``grid.cell_size``, ``CG.tol``, ``params.k``) and says
what it expected, so that a scene file, the command line and the Python API report the same
thing.
"""

from __future__ import annotations

import math

import numpy as np


class ConfigError(ValueError):
    """A scene or parameter value that the solver cannot accept (says which and why)."""


def require(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


def finite_value(name: str, value: float) -> float:
    if isinstance(value, (bool, str, bytes)):  # float("1") and float(True) would pass silently
        raise ConfigError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{name} must be a number, got {value!r}") from None
    require(math.isfinite(v), f"{name} must be finite, got {value!r}")
    return v


def integer_in(name: str, value, lo: int, hi: int) -> int:
    """An integer lo..hi (an integral float such as 2.0 is accepted)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{name} must be an integer {lo}..{hi}, got {value!r}")
    require(math.isfinite(value) and int(value) == value and lo <= int(value) <= hi,
             f"{name} must be an integer {lo}..{hi}, got {value!r}")
    return int(value)


def as_items(name: str, value, single: tuple = ()) -> tuple:
    """A list or tuple as a tuple; an instance of one of the `single` types as a 1-tuple."""
    if isinstance(value, (list, tuple)):
        return tuple(value)
    if single and isinstance(value, single):
        return (value,)
    raise ConfigError(f"{name} must be a list, got {value!r}")


