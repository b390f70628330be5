"""The batch axis over every device JAX sees (one CPU, GPUs, several hosts): mesh, split, gather."""

from __future__ import annotations

import jax
import numpy as np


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
