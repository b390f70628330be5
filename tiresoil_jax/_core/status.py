"""Per-case status codes returned inside jit/vmap instead of exceptions."""

from __future__ import annotations

import enum

import numpy as np


class Status(enum.IntEnum):
    """Outcome of one case. Outputs of a case whose status is not OK are NaN."""

    OK = 0
    #: an input is NaN/inf or outside its allowed range (see the eager error for which)
    INVALID_INPUT = 1
    #: the load exceeds what the tire can carry before it bottoms (max deflection)
    #: or before the soil reaches the axle
    OVERLOAD = 2
    #: the root-find did not reach its tolerance (a bug or an extreme case: report it)
    NOT_CONVERGED = 3
    #: Model B in a ground roll: a tire load or inflation outside its force table, or a table node
    #: that failed (overloaded tire) is needed for this case
    OUT_OF_TABLE = 4


_MESSAGES = {
    Status.OK: "ok",
    Status.INVALID_INPUT: "invalid input (NaN, inf or out of range)",
    Status.OVERLOAD: "load exceeds the tire's capacity before its deflection limit",
    Status.NOT_CONVERGED: "root-find did not converge",
    Status.OUT_OF_TABLE: "Model B force table: load/inflation outside its grid, or a failed (overloaded) node",
}


def status_code(valid, feasible, converged):
    """The per-case status, in precedence INVALID_INPUT > OVERLOAD > NOT_CONVERGED > OK (int32, jit-safe)."""
    import jax.numpy as jnp

    return jnp.where(
        ~valid,
        Status.INVALID_INPUT,
        jnp.where(~feasible, Status.OVERLOAD, jnp.where(converged, Status.OK, Status.NOT_CONVERGED)),
    ).astype(jnp.int32)


def status_message(code) -> str | np.ndarray:
    """Human-readable text of a status code (or an array of them)."""
    codes = np.asarray(code)
    if codes.ndim == 0:
        return _MESSAGES[Status(int(codes))]
    return np.vectorize(lambda c: _MESSAGES[Status(int(c))], otypes=[object])(codes)
