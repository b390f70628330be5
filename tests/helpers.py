"""Helpers the physics tests share: central differences and result comparisons."""

from __future__ import annotations

import numpy as np


def central_difference(f, x, index: int, step: float):
    """(f(x + h e_i) - f(x - h e_i)) / (2 h) for a 1-D float array ``x``; f returns an array (numpy)."""
    x = np.asarray(x, dtype=float)
    plus, minus = x.copy(), x.copy()
    plus[index] += step
    minus[index] -= step
    return (np.asarray(f(plus), dtype=float) - np.asarray(f(minus), dtype=float)) / (2.0 * step)


def assert_case_matches_batch(single, batch, index, *, rtol, atol=0.0, fields=None):
    """Every float field (or those named) of the result ``single`` equals case ``index`` of ``batch``."""
    names = fields or single._fields
    for name in names:
        a, b = np.asarray(getattr(single, name)), np.asarray(getattr(batch, name))[index]
        if np.issubdtype(a.dtype, np.floating):
            np.testing.assert_allclose(a, b, rtol=rtol, atol=atol, err_msg=name)
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)


def precision_check_rolls() -> dict:
    """Takeoff and landing rolls (distances and statuses) of the reference C-130 on sand (Model A) and
    CBR 4 (Model B), 2 weights x 2 inflations, in whatever precision JAX runs: the float32 test runs
    it in a float32 process and in its own (float64) one."""
    import jax.numpy as jnp

    import tiresoil_jax as ts

    ac = ts.load_aircraft("c130e_reference")
    w = jnp.array([100e3, 140e3])[:, None]
    p = jnp.array([60.0, 85.0])[None, :]
    out = {}
    for name, soil in (("sand", ts.bekker_soil("paper_sand")), ("cbr4", ts.soil_from_cbr(4.0))):
        for op, fn in (("t", ts.takeoff_ground_roll), ("l", ts.landing_ground_roll)):
            r = fn(ac, soil, w, 0.0, 95.0, p, on_error="status")
            out[name + op] = np.asarray(r.distance_ft, np.float64)
            out[name + op + "s"] = np.asarray(r.status)
            out["dtype"] = str(r.distance_ft.dtype)
    return out


def codegen_check_values() -> dict:
    """Model A equilibria (sand and a random-ish soil, static to above V_cr) and Model B rolling contacts
    (two soils, two speeds): the values the XLA code-generation test computes in two processes."""
    import jax.numpy as jnp

    import tiresoil_jax as ts

    tire = ts.Tire(
        radius_in=jnp.array([20.0, 22.0, 25.0]),
        width_in=jnp.array([13.0, 15.0, 17.0]),
        inflation_psi=jnp.array([45.0, 70.0, 95.0]),
        carcass_psi=jnp.array([3.0, 5.0, 8.0]),
    )
    out = {}
    for name, soil in (
        ("sand", ts.bekker_soil("paper_sand")),
        ("clay", ts.replace(ts.bekker_soil("paper_sand"), k_c=12.0, k_phi=9.0, n=0.6)),
    ):
        for speed in (0.0, 60.0, 140.0):
            eq = ts.tire_equilibrium(tire, soil, jnp.array([4e3, 12e3, 25e3]), speed, on_error="status")
            for field in ("sinkage_in", "drag_lb", "theta_rad", "status"):
                out[f"{name}{speed:g}_{field}"] = np.asarray(getattr(eq, field))
    spring = ts.pi_tire(15)
    for cbr in (2.0, 6.0):
        c = ts.rolling_contact(
            spring, ts.soil_from_cbr(cbr), 9300.0, jnp.array([5.0, 40.0]), on_error="status"
        )
        for field in ("drag_lb", "sinkage_in", "status"):
            out[f"cbr{cbr:g}_{field}"] = np.asarray(getattr(c, field))
    return out
