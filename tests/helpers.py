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
