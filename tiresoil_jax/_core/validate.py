"""Input validation: eager errors at the boundary, validity masks inside jit.

One table of rules serves both. Each model keeps one table, keyed by field path
(``"tire.radius_in"``, ``"soil.n"``, ``"load_lb"``), of ``Rule``s: the allowed
range and the harmless value swapped in for an invalid lane under jit.
``check_fields`` raises a ``ValueError`` naming the field, the offending value (and
its index in a batch) and the allowed range; ``fields_ok`` gives the per-case
boolean used to set status codes under jit and ``substitute`` the safe case.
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


@dataclasses.dataclass(frozen=True)
class OneOf:
    """A choice among a few exact values (a numeric code of a mode), with their names for messages."""

    values: tuple[float, ...]
    names: tuple[str, ...] = ()

    def ok(self, x, xp=np):
        good = False
        for v in self.values:
            good = good | (x == v)
        return xp.isfinite(x) & good

    def __str__(self):
        named = (
            (f"{v:g} ({n})" for v, n in zip(self.values, self.names)) if self.names else map(str, self.values)
        )
        return "one of " + ", ".join(named)


POSITIVE = Range(0.0, lower_open=True)
NON_NEGATIVE = Range(0.0)


@dataclasses.dataclass(frozen=True)
class Rule:
    """A field's allowed range, and the valid value swapped in for it in an invalid lane under jit
    (so that no NaN or out-of-range value enters a solver and slows or poisons the batch)."""

    allowed: Range
    safe: float


def _items(name: str, tree):
    """(field path, leaf) pairs of a parameter pytree (``name.field``) or of a plain array (``name``)."""
    fields = getattr(tree, "_field_names", None)
    if fields is None:
        return [(name, tree)]
    return [(f"{name}.{f}", getattr(tree, f)) for f in fields if getattr(tree, f) is not None]


def floats(name: str, tree):
    """A parameter pytree with every field as a float array (a TypeError naming ``name.field`` otherwise)."""
    leaves = [as_float(path, value) for path, value in _items(name, tree)]
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(tree), leaves)


def broadcast_shape_or_raise(**trees) -> tuple[int, ...]:
    """The broadcast shape of all fields of ``trees``, or a ValueError listing each field's shape."""
    items = [item for name, tree in trees.items() for item in _items(name, tree)]
    try:
        return jnp.broadcast_shapes(*(jnp.shape(v) for _, v in items))
    except ValueError as err:
        shapes = ", ".join(f"{path}: {jnp.shape(v)}" for path, v in items)
        raise ValueError(f"inputs do not broadcast together ({shapes})") from err


def check_fields(rules, **trees) -> None:
    """Eager: a ValueError naming the first field of ``trees`` (by path) outside its rule's range."""
    for name, tree in trees.items():
        for path, value in _items(name, tree):
            check_eager(path, value, rules[path].allowed)


def fields_ok(rules, **trees) -> jax.Array:
    """Jit-safe: True where every field of ``trees`` is inside its rule's range (the broadcast shape)."""
    return valid_mask(
        (value, rules[path].allowed) for name, tree in trees.items() for path, value in _items(name, tree)
    )


def substitute(rules, ok, **trees):
    """``trees`` (a dict by name) with every field replaced by its rule's safe value where ``ok`` is False."""
    out = {}
    for name, tree in trees.items():
        safe = [jnp.where(ok, value, rules[path].safe) for path, value in _items(name, tree)]
        if getattr(tree, "_field_names", None) is None:
            out[name] = safe[0]
        else:
            out[name] = jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(tree), safe)
    return out


def is_concrete(*trees) -> bool:
    """True when no leaf is a JAX tracer (we are called eagerly, not under jit/vmap/grad)."""
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(trees))


def check_eager(name: str, value, allowed: Range | OneOf) -> None:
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


def check_choice(name: str, value, allowed) -> None:
    """A static option naming one of ``allowed``: else a ValueError naming the option, the value and
    the choices."""
    if value not in allowed:
        raise ValueError(f"{name} = {value!r}; allowed: {', '.join(map(repr, allowed))}")


def check_bool_option(name: str, value) -> bool:
    """A static on/off option: True or False (a numpy bool too), else a TypeError naming it."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} = {value!r} must be True or False")
    return bool(value)


def valid_mask(pairs) -> jax.Array:
    """Elementwise AND of ``allowed.ok(value)`` over (value, allowed) pairs (jit-safe).

    The ``Range`` checks run on one stacked array against constant bound vectors: checked one by
    one, each field's became a fused kernel of its own (62 of a calibration program's 861, and
    XLA:CPU's compile time grows with the kernels). ``OneOf`` checks stay separate (few).
    """
    pairs = [(jnp.asarray(value), allowed) for value, allowed in pairs]
    ranges = [(v, a) for v, a in pairs if isinstance(a, Range)]
    checks = [a.ok(v, xp=jnp) for v, a in pairs if not isinstance(a, Range)]
    if ranges:
        x = stacked([v for v, _ in ranges])
        lower, upper, lower_open, upper_open = (
            np.array([getattr(a, f) for _, a in ranges])
            for f in ("lower", "upper", "lower_open", "upper_open")
        )
        lo = jnp.where(lower_open, x > lower, x >= lower)
        hi = jnp.where(upper_open, x < upper, x <= upper)
        checks.append(all_along_last(jnp.isfinite(x) & lo & hi))
    return all_true(checks)


def stacked(values) -> jax.Array:
    """The arrays ``values`` broadcast to one shape and stacked on a new last axis (jit-safe)."""
    values = [jnp.asarray(v) for v in values]
    shape = jnp.broadcast_shapes(*(v.shape for v in values))
    return jnp.stack([jnp.broadcast_to(v, shape) for v in values], axis=-1)


def all_along_last(checks) -> jax.Array:
    """AND of a boolean array along its last axis, as a count (see ``all_true`` for why)."""
    return jnp.sum(checks.astype(jnp.int32), axis=-1) == checks.shape[-1]


def all_true(checks) -> jax.Array:
    """Elementwise AND of boolean arrays (broadcasting), as one count over a stacked axis (jit-safe).

    Not a chain of ``&``: XLA fuses such a chain into every consumer of the mask, and a lane's
    validity feeds every field it substitutes, so the whole chain was compiled 20-odd times (a
    takeoff's compile fell from 17 to 12 s with the count). XLA does not duplicate a reduction.
    (Nor ``jnp.all`` of a stack: XLA splits a reduction of a concatenation back into the chain.)
    """
    checks = list(checks)
    if not checks:
        return jnp.asarray(True)
    return all_along_last(stacked(checks))
