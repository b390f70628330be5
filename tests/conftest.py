import gc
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

# Strict dtype promotion in the tests: an implicit cast (float32 meeting float64, an int index
# meeting a float) is an error here, not a silent change of precision. Subprocesses (the CLI, the
# notebooks) run with JAX's default, as users do.
jax.config.update("jax_numpy_dtype_promotion", "strict")


def _memory_maps() -> int:
    try:
        with open("/proc/self/maps") as f:
            return sum(1 for _ in f)
    except OSError:  # not Linux
        return 0


@pytest.fixture(autouse=True, scope="module")
def _free_compiled_programs(request):
    """Drop the compiled programs of each test module when it ends.

    XLA:CPU maps every compiled executable into many memory regions (about 1,150 for one
    ground-roll program, jaxlib 0.10.2), and a process keeps them until its jit caches let go:
    23,133 regions after 8.5 minutes of the vehicle and Model A tests in one process, while an
    xdist worker runs for 45. Past Linux's vm.max_map_count (65,530) LLVM's next allocation
    fails and the process aborts (or segfaults) in whatever test compiles then: the likely cause
    of four worker crashes in the last three full runs, in different tests, each passing alone.
    Clearing the caches frees the regions (measured: 7,717 -> 869 after six programs); a graph
    compiled again is read from the persistent cache above.
    """
    yield
    before = _memory_maps()
    jax.clear_caches()
    gc.collect()
    log = os.environ.get("TIRESOIL_TEST_MAPS_LOG")  # where each module's regions go, to check the margin
    if log:
        with open(log, "a") as f:
            f.write(f"{os.getpid()} {request.module.__name__} {before} {_memory_maps()}\n")


@pytest.fixture
def c130_main_tire():
    """56x20.00-20 main tire of the C-130 class at the paper's 60 psi, p_c = 6 psi."""
    return ts.Tire(radius_in=28.0, width_in=20.0, inflation_psi=60.0, carcass_psi=6.0)


@pytest.fixture
def sand():
    return ts.bekker_soil("paper_sand")


@pytest.fixture(scope="module")
def cal():
    """The default aircraft: the reference C-130E with its stored no-soil calibration."""
    return ts.load_aircraft("c130e_calibrated")


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


# Opt-in: where the suite's time goes. TIRESOIL_TEST_COMPILE_LOG=FILE appends one line per test:
# its id, XLA backend-compile seconds and count, lowering seconds, persistent-cache hits.
_COMPILE_LOG = os.environ.get("TIRESOIL_TEST_COMPILE_LOG")
_NO_COMPILES = {"backend_s": 0.0, "compiles": 0, "lower_s": 0.0, "hits": 0}
_compile_tally = dict(_NO_COMPILES)

if _COMPILE_LOG:

    def _on_duration(event, duration, **_):
        if event == "/jax/core/compile/backend_compile_duration":
            _compile_tally["backend_s"] += duration
            _compile_tally["compiles"] += 1
        elif event in (
            "/jax/core/compile/jaxpr_to_mlir_module_duration",
            "/jax/core/compile/jaxpr_trace_duration",
        ):
            _compile_tally["lower_s"] += duration

    def _on_event(event, **_):
        if event == "/jax/compilation_cache/cache_hits":
            _compile_tally["hits"] += 1

    jax.monitoring.register_event_duration_secs_listener(_on_duration)
    jax.monitoring.register_event_listener(_on_event)

    @pytest.fixture(autouse=True)
    def _log_compile_time(request):
        _compile_tally.update(_NO_COMPILES)
        yield
        t = _compile_tally
        with open(_COMPILE_LOG, "a") as f:
            f.write(
                f"{request.node.nodeid}\t{t['backend_s']:.2f}\t{t['compiles']}\t{t['lower_s']:.2f}\t{t['hits']}\n"
            )
