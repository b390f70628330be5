"""Batched iterations whose cost is the typical lane's, not the slowest lane's.

Under ``vmap`` a ``while_loop`` runs every lane until the last one is done: one case that
needs 30 Newton steps makes a batch of a thousand cases that need 5 cost 30 steps each.
``iterate_lanes`` offers every lane a fixed, small number of steps (the work almost every
lane needs), a block of lanes at a time, then gathers the lanes still running into a buffer
of the same size and finishes them there, scattering their states back. Each lane goes
through exactly the sequence of states it would alone, so the result does not depend on
which other lanes share its batch.

No gradient flows through the iterations (callers attach theirs by the implicit function
theorem, ``roots.solved_state`` or ``roots.implicit_root``).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np


class _Packed:
    """A pytree of per-lane arrays (leading axis L) as one (L, width) array per dtype, and back.

    Why: gathering and scattering lanes leaf by leaf made one fused kernel per leaf and operation
    (a gear solve's state and inputs have about 60 leaves: 110 of the 790 kernels of a Model A
    calibration program). Packed, each is one kernel per dtype. The iterations themselves run on
    the unpacked pytree, where each leaf's select fuses into the step that computes it.
    """

    def __init__(self, tree):
        leaves, self.treedef = jax.tree_util.tree_flatten(tree)
        self.layout = []  # per leaf: (dtype, offset, size, trailing shape)
        widths: dict = {}
        for leaf in leaves:
            dtype, trailing = jnp.dtype(leaf.dtype), tuple(leaf.shape[1:])
            size = int(np.prod(trailing, dtype=np.int64))
            self.layout.append((dtype, widths.get(dtype, 0), size, trailing))
            widths[dtype] = widths.get(dtype, 0) + size
        self.dtypes = tuple(widths)

    def pack(self, tree):
        """{dtype: (L, width)} of a tree with this structure (leading axis L on every leaf)."""
        leaves = jax.tree_util.tree_leaves(tree)
        lanes = leaves[0].shape[0]
        parts: dict = {dtype: [] for dtype in self.dtypes}
        for leaf, (dtype, *_) in zip(leaves, self.layout):
            parts[dtype].append(jnp.reshape(leaf, (lanes, -1)))
        return {dtype: jnp.concatenate(parts[dtype], axis=1) for dtype in self.dtypes}

    def unpack(self, packed):
        """The tree of ``pack``'s result."""
        lanes = next(iter(packed.values())).shape[0]
        leaves = []
        for dtype, offset, size, trailing in self.layout:
            leaves.append(packed[dtype][:, offset : offset + size].reshape((lanes, *trailing)))
        return jax.tree_util.tree_unflatten(self.treedef, leaves)


def iterate_lanes(
    step: Callable,
    active: Callable,
    args,
    state,
    *,
    first_steps: int,
    buffer: int,
):
    """Iterate ``state = step(args, state)`` per lane while ``active(args, state)``.

    Args:
        step: ``(args_lane, state_lane) -> state_lane``, one iteration of one lane.
        active: ``(args_lane, state_lane) -> bool[]``, whether the lane needs another step.
            It must turn False after finitely many steps (an iteration cap in the state).
        args: pytree of per-lane constants, every leaf with leading axis L.
        state: pytree of per-lane states, every leaf with leading axis L.
        first_steps: steps every lane is offered in the first pass over the batch (a block
            stops early when all its lanes are done).
        buffer: lanes iterated together (at most L): the first pass takes the batch in blocks
            of ``buffer`` lanes, then the lanes still active are gathered ``buffer`` at a time
            and iterated until done.

    Returns:
        The final states (leading axis L), each lane's as if it had been iterated alone.

    One loop, whose every pass gathers a block of lanes, iterates it and scatters it back, so that
    the program holds one copy of ``step`` (compile time grows with the copies), and a block of
    ``buffer`` lanes keeps the iteration's intermediates smaller than the whole batch's.
    """
    lanes = jax.tree_util.tree_leaves(state)[0].shape[0]
    if lanes == 0:  # an empty batch: nothing to iterate (and nothing to gather from)
        return state
    buffer = max(1, min(int(buffer), lanes))
    blocks = -(-lanes // buffer)  # passes of the first sweep over the batch
    active_all = jax.vmap(active)
    block = jnp.arange(buffer)  # (the default integer, as jnp.nonzero's indices)
    never = int(jnp.iinfo(block.dtype).max)
    # Lanes gathered and scattered packed (``_Packed``): one kernel per dtype each.
    arg_layout, state_layout = _Packed(args), _Packed(state)
    packed_args = arg_layout.pack(args)

    def take(packed, idx):
        return {k: jnp.take(v, idx, axis=0, mode="clip") for k, v in packed.items()}

    def active_packed(a, s):
        return active_all(arg_layout.unpack(a), state_layout.unpack(s))

    def one_pass(carry):
        k, s = carry
        first_sweep = k < blocks
        # the first sweep: block k of the batch, ``first_steps`` steps; then the first ``buffer``
        # lanes still active, until done. Index ``lanes`` pads a block and is dropped.
        (waiting,) = jnp.nonzero(active_packed(packed_args, s), size=buffer, fill_value=lanes)
        idx = jnp.where(first_sweep, jnp.minimum(k * buffer + block, lanes), waiting)
        limit = jnp.where(first_sweep, first_steps, never)
        # Unpacked for the iterations: there each leaf's select fuses into the step that computes it.
        block_args, block_state = arg_layout.unpack(take(packed_args, idx)), state_layout.unpack(take(s, idx))
        sub = state_layout.pack(_run(step, active, block_args, block_state, idx < lanes, limit))
        return k + 1, {key: s[key].at[idx].set(sub[key], mode="drop") for key in s}

    def more(carry):
        k, s = carry
        return (k < blocks) | jnp.any(active_packed(packed_args, s))

    init = (jnp.zeros((), block.dtype), state_layout.pack(state))
    return state_layout.unpack(jax.lax.while_loop(more, one_pass, init)[1])


def _select(mask, new, old):
    """Per lane: ``new`` where ``mask`` (shape (L,)), else ``old``; pytrees with leading axis L."""

    def pick(n, o):
        return jnp.where(mask.reshape(mask.shape + (1,) * (n.ndim - 1)), n, o)

    return jax.tree_util.tree_map(pick, new, old)


def _run(step: Callable, active: Callable, args, state, mask, max_steps):
    """``step`` on the lanes of ``mask`` that are active, until none is (or ``max_steps`` passes)."""
    step_all = jax.vmap(step)
    active_all = jax.vmap(active)

    def cond(carry):
        k, s = carry
        return jnp.any(mask & active_all(args, s)) & (k < max_steps)

    def body(carry):
        k, s = carry
        return k + 1, _select(mask & active_all(args, s), step_all(args, s), s)

    return jax.lax.while_loop(cond, body, (0, state))[1]
