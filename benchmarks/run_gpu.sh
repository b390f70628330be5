#!/usr/bin/env bash
# Full benchmark suite on the default JAX device (a GPU when jax[cuda] is installed).
set -euo pipefail
cd "$(dirname "$0")/.."
python -c "import jax; print('devices:', jax.devices())"
python -m benchmarks --json benchmarks/results/suite_gpu.json "$@"
