"""Input validation: eager errors at the boundary, validity masks inside jit.

One table of rules serves both: ``check_eager`` raises a ``ValueError`` naming
the field, the offending value (and its index in a batch) and the allowed range;
``valid_mask`` gives the per-case boolean used to set status codes under jit.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np


@dataclasses.dataclass(frozen=True)
class Range:
    """An interval of allowed values; bounds are inclusive unless marked open."""

    lower: float = -math.inf
    upper: float = math.inf
    lower_open: bool = False
    upper_open: bool = False

    def ok(self, x, xp=np):
        lo = (x > self.lower) if self.lower_open else (x >= self.lower)
        hi = (x < self.upper) if self.upper_open else (x <= self.upper)
        return xp.isfinite(x) & lo & hi

    def __str__(self):
        left = "(" if self.lower_open or math.isinf(self.lower) else "["
        right = ")" if self.upper_open or math.isinf(self.upper) else "]"
        return f"{left}{self.lower:g}, {self.upper:g}{right} (finite)"


POSITIVE = Range(0.0, lower_open=True)
NON_NEGATIVE = Range(0.0)


def is_concrete(*trees) -> bool:
    """True when no leaf is a JAX tracer (we are called eagerly, not under jit/vmap/grad)."""
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(trees))


def check_eager(name: str, value, allowed: Range) -> None:
    """Raise ValueError if any element of ``value`` is outside ``allowed``."""
    arr = np.asarray(value, dtype=float)
    bad = ~allowed.ok(arr)
    if not bad.any():
        return
    if arr.ndim == 0:
        where = ""
        shown = arr.item()
    else:
        idx = tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), arr.shape))
        where = f" at index {idx} (of {int(bad.sum())} bad values in shape {arr.shape})"
        shown = arr[idx].item()
    raise ValueError(f"{name} = {shown!r}{where} is outside the allowed range {allowed}")


def as_float(name: str, value):
    """``jnp.asarray(value, float)``, or a TypeError naming the field when it is not numeric."""
    if isinstance(value, (str, bytes)) or value is None:
        raise TypeError(f"{name} = {value!r} is not a number (or an array of numbers)")
    try:
        return jnp.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name} = {value!r} is not a number (or an array of numbers)") from err


def check_int_option(name: str, value, lower: int, upper: int) -> int:
    """A static integer option in [lower, upper]: a TypeError (not an integer) or ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} = {value!r} must be an integer in [{lower}, {upper}]")
    if not lower <= int(value) <= upper:
        raise ValueError(f"{name} = {value!r} is outside the allowed range [{lower}, {upper}]")
    return int(value)


def valid_mask(pairs) -> jax.Array:
    """Elementwise AND of ``allowed.ok(value)`` over (value, allowed) pairs (jit-safe)."""
    mask = True
    for value, allowed in pairs:
        mask = mask & allowed.ok(value, xp=jnp)
    return mask
