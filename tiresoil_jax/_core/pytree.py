"""Frozen parameter pytrees.

Every parameter set of the toolkit (tire, soil, ...) is a frozen dataclass whose
fields are all array leaves. Batched parameters are the same classes holding
arrays with leading axes. Unflattening bypasses ``__init__`` so that JAX can
rebuild the objects with tracers or sentinel leaves.
"""

from __future__ import annotations

import dataclasses
from typing import TypeVar

import jax
import jax.numpy as jnp
import numpy as np

from .validate import is_concrete

T = TypeVar("T")


def params_pytree(cls: type[T]) -> type[T]:
    """Make ``cls`` a frozen dataclass and register it as a JAX pytree node.

    All dataclass fields become pytree leaves (children), in field order.
    """
    cls = dataclasses.dataclass(frozen=True, repr=True, eq=False)(cls)
    names = tuple(f.name for f in dataclasses.fields(cls))

    def flatten(obj):
        return tuple(getattr(obj, name) for name in names), None

    def flatten_with_keys(obj):
        return (
            tuple((jax.tree_util.GetAttrKey(name), getattr(obj, name)) for name in names),
            None,
        )

    def unflatten(_aux, children):
        obj = object.__new__(cls)
        for name, value in zip(names, children):
            object.__setattr__(obj, name, value)
        return obj

    jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
    cls._field_names = names  # type: ignore[attr-defined]
    return cls


def replace(obj: T, **changes) -> T:
    """A copy of the parameter pytree ``obj`` with some fields replaced."""
    names = obj._field_names  # type: ignore[attr-defined]
    unknown = set(changes) - set(names)
    if unknown:
        raise TypeError(f"{type(obj).__name__} has no field(s) {sorted(unknown)}; fields are {list(names)}")
    # Built field by field (like unflattening, without __init__): a field may be None (left out of
    # the leaves, e.g. a shared array kept outside a vmap) and be set again here.
    new = object.__new__(type(obj))
    for name in names:
        object.__setattr__(new, name, changes.get(name, getattr(obj, name)))
    return new


def broadcast_batch(batch_fn, *trees):
    """``batch_fn`` on every case of the broadcast of all leaves of ``trees``, shaped like the broadcast.

    The leaves of ``trees`` (arrays, or pytrees of arrays) are broadcast to one shape S and
    flattened to one batch axis; ``batch_fn`` gets the trees with 1-D leaves of length prod(S)
    (so ``jax.vmap(scalar_fn)`` is the usual ``batch_fn``) and returns a pytree whose leaves have
    that leading axis, and maybe trailing ones. Each is reshaped to S + its trailing shape.
    """
    leaves, treedef = jax.tree_util.tree_flatten(trees)
    shape = jnp.broadcast_shapes(*(jnp.shape(x) for x in leaves))
    flat = [jnp.broadcast_to(x, shape).reshape(-1) for x in leaves]
    out = batch_fn(*jax.tree_util.tree_unflatten(treedef, flat))
    return jax.tree_util.tree_map(lambda v: v.reshape(shape + v.shape[1:]), out)


def bucket_size(cases: int) -> int:
    """How many lanes a batch of ``cases`` runs as: at least 8, then the next multiple of 8 up to 64,
    of 64 up to 1024, of 1024 beyond (at most 7, 63, 1023 padded lanes: under 2x the work, and
    nothing next to a compile). A single case runs in 8 lanes too, so that it is the same program,
    lane for lane, as any small batch holding it: the same answer to the last bit."""
    if cases <= 0:
        return 0
    for step, top in ((8, 64), (64, 1024)):
        if cases <= top:
            return -(-cases // step) * step
    return -(-cases // 1024) * 1024


def padded_batch(*trees):
    """The leaves of ``trees`` broadcast to one shape S, flattened and padded by copies of the first
    case to ``bucket_size(prod(S))`` lanes, and the function that undoes it on an output pytree
    (the padding sliced off each leaf's leading axis, the rest reshaped to S + its trailing shape).

    Why: a jitted entry point compiles once per input signature (every leaf's shape), about 30 s
    for a Model A ground roll on 2 cores. Called on these canonical 1-D batches, one compiled program
    serves every call of a bucket, whatever the shapes the caller broadcast (a notebook trying a
    few weights, a test suite, the persistent compilation cache across processes). The padded lanes
    repeat a real case, so they converge with it and hold no batch-wide loop longer.
    """
    leaves, treedef = jax.tree_util.tree_flatten(trees)
    shape = tuple(jnp.broadcast_shapes(*(jnp.shape(x) for x in leaves)))
    cases = int(np.prod(shape, dtype=np.int64))
    lanes = bucket_size(cases)
    concrete = is_concrete(leaves)
    xp = np if concrete else jnp  # numpy for concrete leaves: no small XLA program per leaf shape

    def pad(x):
        flat = xp.reshape(xp.broadcast_to(xp.asarray(x), shape), (cases,))
        if lanes > cases:
            flat = xp.concatenate([flat, xp.broadcast_to(flat[:1], (lanes - cases,))])
        return jnp.asarray(flat) if concrete else flat

    def unpad(out):
        return jax.tree_util.tree_map(lambda v: v[:cases].reshape(shape + v.shape[1:]), out)

    return jax.tree_util.tree_unflatten(treedef, [pad(x) for x in leaves]), unpad
