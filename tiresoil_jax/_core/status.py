"""Per-case status codes returned inside jit/vmap instead of exceptions, and the one path that
turns them into exceptions at an eager entry point (``on_error="raise"``)."""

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

    def __str__(self) -> str:  # "OK", not "0": a printed status says what it is
        return self.name

    def __format__(self, spec: str) -> str:
        return self.name if not spec else format(int(self), spec)


_MESSAGES = {
    Status.OK: "ok",
    Status.INVALID_INPUT: "invalid input (NaN, inf or out of range)",
    Status.OVERLOAD: "load exceeds the tire's capacity before its deflection limit",
    Status.NOT_CONVERGED: "root-find did not converge",
    Status.OUT_OF_TABLE: "Model B force table: load/inflation outside its grid, or a failed (overloaded) node",
}


class StatusError(Exception):
    """A case of an eager call (``on_error="raise"``) did not end OK.

    Attributes: ``status`` (the first bad case's ``Status``), ``index`` (its index in the
    broadcast batch, ``()`` for a scalar call) and ``count`` (bad cases in all). Each status
    has its own subclass, which is also a ``ValueError`` (the input is at fault) or a
    ``RuntimeError`` (the solver is).
    """

    status: Status

    def __init__(self, message: str, *, index: tuple[int, ...] = (), count: int = 1, hint: str = ""):
        super().__init__(message + hint)
        #: the message without the Python hint (``on_error="status"``): what the CLI prints
        self.reason = message
        self.index = index
        self.count = count


class InvalidInputError(StatusError, ValueError):
    """An input is NaN, inf or outside its allowed range (``Status.INVALID_INPUT``)."""

    status = Status.INVALID_INPUT


class OverloadError(StatusError, ValueError):
    """The load exceeds what the tire carries on this soil (``Status.OVERLOAD``)."""

    status = Status.OVERLOAD


class NotConvergedError(StatusError, RuntimeError):
    """A root-find did not reach its tolerance inside the documented ranges (``Status.NOT_CONVERGED``): report it."""

    status = Status.NOT_CONVERGED


class OutOfTableError(StatusError, ValueError):
    """Model B forces are needed outside the force tables (``Status.OUT_OF_TABLE``)."""

    status = Status.OUT_OF_TABLE


_ERRORS = {cls.status: cls for cls in (InvalidInputError, OverloadError, NotConvergedError, OutOfTableError)}
ON_ERROR = ("raise", "status")


def raises_eagerly(on_error: str) -> bool:
    """Checks the ``on_error`` option; True when it asks for exceptions."""
    if on_error not in ON_ERROR:
        raise ValueError(f"on_error = {on_error!r}; allowed: 'raise', 'status'")
    return on_error == "raise"


def raise_on_status(entry: str, status, detail=None) -> None:
    """Raises the ``StatusError`` subclass of the first case whose status is not OK.

    ``entry`` names the function (the message starts with it); ``detail(code, index)``, if
    given, returns the entry point's own description of that case (its load, speed, ...),
    otherwise the status's standard message is used. Every message ends by naming the
    index, the number of bad cases and the ``on_error="status"`` alternative.
    """
    status = np.asarray(status)
    bad = status != Status.OK
    if not bad.any():
        return
    index = tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), status.shape)) if status.ndim else ()
    code = Status(int(status[index]))
    text = detail(code, index) if detail is not None else None
    where = f" at index {index}" if status.ndim else ""
    count = int(bad.sum())
    also = f" ({count} case(s) in all)" if count > 1 else ""
    report = "; please report it" if code == Status.NOT_CONVERGED else ""
    raise _ERRORS[code](
        f"{entry}: {text or _MESSAGES[code]}{where}{also}{report}",
        hint=f"; pass on_error='status' to get Status.{code.name} instead",
        index=index,
        count=count,
    )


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
