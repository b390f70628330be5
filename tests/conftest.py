import os
import tempfile

import numpy as np
import pytest

# One persistent XLA compilation cache for the session, shared with the subprocesses and notebook
# kernels the tests start (they compile the same sweep and ground-roll graphs again).
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="tiresoil_xla_"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
os.environ.setdefault("TIRESOIL_JAX_CACHE_DIR", os.environ["JAX_COMPILATION_CACHE_DIR"])
# The CLI's Model B force-table cache: the session's own, never the user's ~/.cache.
os.environ["TIRESOIL_JAX_TABLE_CACHE_DIR"] = tempfile.mkdtemp(prefix="tiresoil_tables_")

import jax

import tiresoil_jax as ts

# The test processes themselves neither write nor read that cache: in two full runs in a row (one
# local, one CI) an xdist worker segfaulted in a Model B test, once seen inside XLA:CPU's executable
# serialisation (compilation_cache.put_executable_and_time -> executable.serialize()); the same
# tests alone, with a fresh cache, passed 8 of 8 times. Only the subprocesses use the cache.
jax.config.update("jax_enable_compilation_cache", False)

# Strict dtype promotion in the tests: an implicit cast (float32 meeting float64, an int index
# meeting a float) is an error here, not a silent change of precision. Subprocesses (the CLI, the
# notebooks) run with JAX's default, as users do.
jax.config.update("jax_numpy_dtype_promotion", "strict")


@pytest.fixture
def c130_main_tire():
    """56x20.00-20 main tire of the C-130 class at the paper's 60 psi, p_c = 6 psi."""
    return ts.Tire(radius_in=28.0, width_in=20.0, inflation_psi=60.0, carcass_psi=6.0)


@pytest.fixture
def sand():
    return ts.bekker_soil("paper_sand")


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)
