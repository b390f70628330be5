"""Model A (spec 01): Bekker sinkage and dynamic soil pressure on a flattening tire.

Parameters (``_params``), the capped soil forces on an arc (``_bekker``), the tire's vertical
equilibrium (``_equilibrium``) and the bundled soils (``_presets``). Depends only on ``_core``.
The public names are re-exported from ``tiresoil_jax``.
"""
