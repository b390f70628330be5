"""Batched iterations whose cost is the typical lane's, not the slowest lane's.

Under ``vmap`` a ``while_loop`` runs every lane until the last one is done: one case that
needs 30 Newton steps makes a batch of a thousand cases that need 5 cost 30 steps each.
``iterate_lanes`` runs the batch together for a fixed, small number of steps (the work
almost every lane needs), then gathers the lanes still running into a small buffer and
finishes them there, ``buffer`` lanes at a time, scattering their states back. Each lane
goes through exactly the sequence of states it would alone, so the result does not depend
on which other lanes share its batch.

No gradient flows through the iterations (callers attach theirs by the implicit function
theorem, ``roots.implicit_root``).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp


def _select(mask, new, old):
    """Per lane: ``new`` where ``mask`` (shape (L,)), else ``old``; pytrees with leading axis L."""

    def pick(n, o):
        return jnp.where(mask.reshape(mask.shape + (1,) * (n.ndim - 1)), n, o)

    return jax.tree_util.tree_map(pick, new, old)


def _run(step: Callable, active: Callable, args, state, mask, max_steps=None):
    """``step`` on the lanes of ``mask`` that are active, until none is (or ``max_steps`` passes)."""
    step_all = jax.vmap(step)
    active_all = jax.vmap(active)

    def cond(carry):
        k, s = carry
        more = jnp.any(mask & active_all(args, s))
        return more if max_steps is None else more & (k < max_steps)

    def body(carry):
        k, s = carry
        return k + 1, _select(mask & active_all(args, s), step_all(args, s), s)

    return jax.lax.while_loop(cond, body, (0, state))[1]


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
        first_steps: steps every lane is offered together (the batch stops early when all
            lanes are done).
        buffer: how many of the lanes still active after that are finished together.

    Returns:
        The final states (leading axis L), each lane's as if it had been iterated alone.
    """
    lanes = jax.tree_util.tree_leaves(state)[0].shape[0]
    if lanes == 0:  # an empty batch: nothing to iterate (and nothing to gather from)
        return state
    everyone = jnp.ones((lanes,), dtype=bool)
    state = _run(step, active, args, state, everyone, first_steps)
    buffer = max(1, min(int(buffer), lanes))
    active_all = jax.vmap(active)

    def take(tree, idx):
        return jax.tree_util.tree_map(lambda t: jnp.take(t, idx, axis=0, mode="clip"), tree)

    def finish_some(s):
        # the first ``buffer`` lanes still active; index ``lanes`` pads the buffer and is dropped
        (idx,) = jnp.nonzero(active_all(args, s), size=buffer, fill_value=lanes)
        sub = _run(step, active, take(args, idx), take(s, idx), idx < lanes)
        return jax.tree_util.tree_map(lambda t, v: t.at[idx].set(v, mode="drop"), s, sub)

    return jax.lax.while_loop(lambda s: jnp.any(active_all(args, s)), finish_some, state)
