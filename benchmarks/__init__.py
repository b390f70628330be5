"""Benchmarks of tiresoil_jax against plain NumPy/SciPy implementations."""
