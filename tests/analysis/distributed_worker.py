"""One process of a two-process sweep (test_distributed): python distributed_worker.py ID PORT OUT CONFIG_JSON."""

import json
import sys

import jax

# Before the first JAX computation (jax.distributed.initialize starts the backend): the package's
# XLA flags take effect only then, as for any user (README, "What import tiresoil_jax changes").
import tiresoil_jax as ts

process_id, port, out, config = int(sys.argv[1]), sys.argv[2], sys.argv[3], json.loads(sys.argv[4])
jax.config.update("jax_cpu_collectives_implementation", "gloo")  # CPU collectives across processes
jax.distributed.initialize(coordinator_address=f"localhost:{port}", num_processes=2, process_id=process_id)
assert jax.process_count() == 2 and len(jax.devices()) == 2 and len(jax.local_devices()) == 1

frame = ts.sweep(config, out)
frame.to_parquet(f"{out}.process{process_id}.parquet")
print(f"process {process_id}: {len(frame)} rows", flush=True)
