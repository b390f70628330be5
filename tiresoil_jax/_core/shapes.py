"""Shape annotations of the public entry points (jaxtyping; documentation, not runtime checks).

Every numeric input of an entry point broadcasts against every other (``*batch``); every
output leaf has the broadcast shape, and strip fields of Model B a trailing axis N.
"""

from __future__ import annotations

from jaxtyping import Array, ArrayLike, Bool, Float, Int

#: A float input that broadcasts with the other inputs (a Python float, a NumPy or a JAX array).
BatchInput = Float[ArrayLike, "*batch"]
#: A float output of the broadcast shape.
BatchFloat = Float[Array, "*batch"]
#: A flag of the broadcast shape.
BatchBool = Bool[Array, "*batch"]
#: A status code (``tiresoil_jax.Status``) of the broadcast shape.
BatchStatus = Int[Array, "*batch"]
#: A per-strip output of Model B: the broadcast shape and the N strips.
StripFloat = Float[Array, "*batch N"]
