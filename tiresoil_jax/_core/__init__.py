"""Shared machinery with no physics: parameter pytrees and ``broadcast_batch``, status codes and
their exceptions, rule tables and input validation, units and constants, the solver layer (scalar
roots, IFT gradients, batched iterations that finish their stragglers apart), least-squares
fitters, quadrature and interpolation rules, polynomial sin/cos/arcsin, device sharding and shape
annotations. Private: the public names that come from
here (``Status``, the ``StatusError`` classes, ``replace``, ``dynamic_pressure_psi``) are
re-exported from ``tiresoil_jax``.
"""
