"""Input checks that raise one clear ``ValueError``: which parameter, which
value, which range is valid. Nothing is ever clipped silently."""
from __future__ import annotations

import math
from typing import Any

import numpy as np


def finite(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def positive(name: str, value: Any, unit: str = "") -> float:
    v = finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} = {value!r}{_u(unit)} is invalid: valid range is (0, inf)")
    return v


def nonnegative(name: str, value: Any, unit: str = "") -> float:
    v = finite(name, value)
    if v < 0.0:
        raise ValueError(f"{name} = {value!r}{_u(unit)} is invalid: valid range is [0, inf)")
    return v


def in_range(name: str, value: Any, lo: float, hi: float, unit: str = "",
             lo_open: bool = False, hi_open: bool = False) -> float:
    v = finite(name, value)
    bad_lo = v <= lo if lo_open else v < lo
    bad_hi = v >= hi if hi_open else v > hi
    if bad_lo or bad_hi:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name} = {value!r}{_u(unit)} is invalid: valid range is {lb}{lo}, {hi}{rb}")
    return v


def positive_int(name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} = {value!r} is invalid: valid range is [{minimum}, inf)")
    return int(value)


def finite_array(name: str, arr: Any, shape: tuple | None = None) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if shape is not None and a.shape != tuple(shape):
        raise ValueError(f"{name} has shape {a.shape}, expected {tuple(shape)}")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"{name} contains a non-finite value at index {tuple(int(i) for i in bad)}")
    return a


def choice(name: str, value: Any, valid) -> Any:
    valid = list(valid)
    if value not in valid:
        raise ValueError(f"unknown {name} {value!r}; valid: {', '.join(map(str, valid))}")
    return value


def substeps(dt, substeps, bound: float, what: str, detail: str = "", safety: float = 0.9):
    """Validated ``(dt, substeps, h)`` for a step of ``dt`` [s] split into
    ``substeps`` (None: the fewest that keep ``h`` within ``safety`` of the stability
    ``bound`` [s]); forcing ``h`` above the bound is an error naming ``what``."""
    import math
    dt = positive("dt", dt, "s")
    if substeps is None:
        substeps = max(1, int(math.ceil(dt / (safety * bound) - 1e-12)))
    substeps = positive_int("substeps", substeps)
    h = dt / substeps
    if h > bound:
        raise ValueError(
            f"dt/substeps = {h:.4g} s exceeds the {what}'s stability bound {bound:.4g} s"
            f"{' (' + detail + ')' if detail else ''}; use substeps >= "
            f"{int(math.ceil(dt / bound))}, or leave substeps=None")
    return dt, substeps, h


def _u(unit: str) -> str:
    return f" {unit}" if unit else ""
