"""per_device: one program per device on its own shard, the answers those of one program."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# Run in a process of its own: the host's device count is fixed when JAX's backend starts.
SCRIPT = r"""
import jax, jax.numpy as jnp, numpy as np
jax.config.update("jax_enable_x64", True)
from tiresoil_jax._core.lanes import iterate_lanes
from tiresoil_jax._core.sharding import case_mesh, per_device, replicate, split

mesh = case_mesh()
assert mesh.devices.size == 4, mesh

@jax.jit
def batched(scale, x, *, steps_cap):
    # Newton on z^2 = scale * x, lanes finished apart: its gathers are what per_device keeps local
    def step(a, s):
        z, k = s
        return z - (z * z - a) / (2 * z), k + 1
    def active(a, s):
        z, k = s
        return (jnp.abs(s[0] * s[0] - a) > 1e-12 * a) & (k < steps_cap)
    a = scale * x["value"]
    z, k = iterate_lanes(step, active, a, (a + 1.0, jnp.zeros(a.shape, jnp.int32)), first_steps=2, buffer=4)
    return {"root": z, "steps": k}

x = np.geomspace(1e-3, 1e6, 64)
want = batched(2.0, {"value": jnp.asarray(x)}, steps_cap=60)
got = per_device(batched, mesh, replicate(jnp.asarray(2.0), mesh), {"value": split(x, mesh)}, steps_cap=60)
assert len(got["root"].sharding.device_set) == 4
np.testing.assert_allclose(np.asarray(got["root"]), np.sqrt(2.0 * x), rtol=1e-12)
np.testing.assert_array_equal(np.asarray(got["steps"]), np.asarray(want["steps"]))
np.testing.assert_allclose(np.asarray(got["root"]), np.asarray(want["root"]), rtol=1e-15)
# the same call again is the cached program (no new trace)
again = per_device(batched, mesh, replicate(jnp.asarray(2.0), mesh), {"value": split(x, mesh)}, steps_cap=60)
np.testing.assert_array_equal(np.asarray(again["root"]), np.asarray(got["root"]))
from tiresoil_jax._core import sharding
assert sharding._per_device.cache_info().misses == 1, sharding._per_device.cache_info()
print("ok")
"""


def test_per_device_equals_one_program_over_4_devices():
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XLA_FLAGS": "--xla_force_host_platform_device_count=4"}
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], check=False, env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().endswith("ok")
