"""The aircraft on its gear (spec 02): atmosphere, aircraft data, the nose/main gear split on
the hard runway, on Model A or on Model B tables (``_gear``), and the takeoff and landing ground
rolls (``_groundroll``). Uses ``model_a`` and ``model_b``; the public names are re-exported from
``tiresoil_jax``.
"""
