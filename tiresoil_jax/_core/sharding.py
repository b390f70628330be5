"""The batch axis over every device JAX sees (one CPU, GPUs, several hosts): mesh, split, gather."""

from __future__ import annotations

import functools

import jax
import numpy as np
from jax.sharding import PartitionSpec as P

CASES = "cases"  #: the mesh axis of the case batch


def case_mesh() -> jax.sharding.Mesh:
    """A 1-D mesh over all devices (all hosts' devices after ``jax.distributed.initialize()``), axis "cases"."""
    return jax.sharding.Mesh(np.array(jax.devices()), ("cases",))


def split(x: np.ndarray, mesh) -> jax.Array:
    """A global array whose leading axis is divided over the mesh (each host supplies its own shards)."""
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("cases"))
    x = np.asarray(x)
    return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])


def replicate(tree, mesh):
    """Every leaf of ``tree`` on every device of the mesh."""
    return jax.device_put(tree, jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec()))


def gather(tree):
    """Numpy copies of global arrays (all-gathered across hosts when there are several)."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        tree = multihost_utils.process_allgather(tree, tiled=True)
    return jax.tree_util.tree_map(np.asarray, tree)


def per_device(fn, mesh, *args, **static):
    """``fn(*args, **static)`` as one program per device, each on its own shard of the cases
    (``shard_map``): every leaf of ``args`` is split (``split``) or replicated (``replicate``) over
    ``mesh``, and every output leaf has the case axis in front.

    Run as one partitioned program instead, the data-dependent gathers of the solvers' lanes
    (``lanes.iterate_lanes``: each pass gathers the lanes still running, wherever they are in the
    batch) cross the devices, and the partitioner replicates that work on each of them.
    """
    program, leaves = _program(fn, mesh, args, static)
    return program(*leaves)


def lower_per_device(fn, mesh, *args, **static) -> jax.stages.Lowered:
    """``per_device``'s program for these arguments, traced and lowered but not compiled or run.

    Its ``.compile()`` (which may run in another thread: XLA releases the GIL) is the executable
    that a later ``per_device`` call with arguments of the same shapes and shardings finds in
    jit's cache.
    """
    program, leaves = _program(fn, mesh, args, static)
    return program.lower(*leaves)


def _program(fn, mesh, args, static):
    """(the cached per-device program of ``fn`` for these arguments' structure, their leaves)."""
    leaves, tree = jax.tree_util.tree_flatten(args)
    specs = tuple(getattr(getattr(leaf, "sharding", None), "spec", P()) for leaf in leaves)
    return _per_device(fn, mesh, tree, specs, tuple(sorted(static.items()))), leaves


@functools.lru_cache(maxsize=64)
def _per_device(fn, mesh, tree, specs, static):
    # Cached on its arguments: a new shard_map each call would be traced and compiled again.
    def local(*leaves):
        return fn(*jax.tree_util.tree_unflatten(tree, leaves), **dict(static))

    return jax.jit(jax.shard_map(local, mesh=mesh, in_specs=specs, out_specs=P(CASES), check_vma=False))
