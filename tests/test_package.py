"""What ``import tiresoil_jax`` changes in the process: the XLA flags it appends, and that the answers
do not depend on them."""

import os
import pathlib
import subprocess
import sys

import numpy as np

ROOT = str(pathlib.Path(__file__).resolve().parent.parent)
FLAGS = ("--xla_cpu_enable_concurrency_optimized_scheduler=false", "--xla_cpu_use_fusion_emitters=false")


def _python(code, *args, **env):
    base = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "TIRESOIL_JAX_KEEP_XLA_FLAGS")}
    run = subprocess.run(
        [sys.executable, "-c", f"import sys; sys.path.insert(0, {ROOT!r}); " + code, *map(str, args)],
        check=False,
        capture_output=True,
        text=True,
        timeout=600,
        env={**base, **env},
    )
    assert run.returncode == 0, run.stderr[-3000:]
    return run.stdout.strip()


def test_import_appends_its_xla_flags_unless_set_or_opted_out():
    show = "import os, tiresoil_jax; print(os.environ.get('XLA_FLAGS', ''))"
    assert _python(show).split() == list(FLAGS)
    # a flag the user set is left as it is, the other one still appended
    own = _python(show, XLA_FLAGS="--xla_cpu_use_fusion_emitters=true").split()
    assert own == ["--xla_cpu_use_fusion_emitters=true", FLAGS[0]]
    assert _python(show, XLA_FLAGS="--xla_dump_to=/x", TIRESOIL_JAX_KEEP_XLA_FLAGS="1") == "--xla_dump_to=/x"


def test_answers_do_not_depend_on_the_code_generation_flag(tmp_path):
    """Model A equilibria and Model B contacts compiled with XLA:CPU's default (MLIR fusion) emitters
    and with the elemental emitters the package selects agree to round-off, regimes and statuses included."""
    code = (
        "import os, numpy as np; from tests.helpers import codegen_check_values; v = codegen_check_values(); "
        "np.savez(sys.argv[1], flags=os.environ.get('XLA_FLAGS', ''), **v)"
    )
    paths = {name: tmp_path / f"{name}.npz" for name in ("package", "xla_default")}
    _python(code, paths["package"])
    _python(code, paths["xla_default"], TIRESOIL_JAX_KEEP_XLA_FLAGS="1", XLA_FLAGS=FLAGS[0])
    package, default = (dict(np.load(p)) for p in paths.values())
    assert str(package.pop("flags")).split() == list(FLAGS) and str(default.pop("flags")) == FLAGS[0]
    assert package.keys() == default.keys() and len(package) == 30
    for key, value in package.items():
        if key.endswith("status"):
            np.testing.assert_array_equal(value, default[key], err_msg=key)
        else:
            np.testing.assert_allclose(value, default[key], rtol=1e-11, atol=1e-12, err_msg=key)
    # the set covers the regimes: an overloaded case, flattened and not, static to above V_cr
    assert np.any(package["clay0_status"] == 2) and np.any(package["sand0_theta_rad"] > 0)
    assert np.any(package["sand140_theta_rad"] == 0) and np.all(package["cbr2_status"] == 0)
