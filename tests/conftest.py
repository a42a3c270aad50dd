import os
from pathlib import Path

# XLA's compiled programs are kept on disk and shared by the test processes (the two pytest-xdist
# workers and the `jmpm` command-line runs the CLI tests start, which inherit these variables): most of
# a test's time is compilation, and many tests compile the same programs (the same scenes with other
# values), so the cache roughly halves the suite's time.  The cache is keyed by the program, the compile
# options and the JAX version, so it is never stale; JMPM_TEST_JAX_CACHE=0 turns it off, JMPM_TEST_JAX_CACHE=<dir> puts it elsewhere.
_cache = os.environ.get("JMPM_TEST_JAX_CACHE", str(Path(__file__).resolve().parent.parent / ".pytest_cache" / "jax"))
if _cache != "0":
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _cache)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "-1")

import jax  # noqa: E402  (after the cache's variables)
import pytest  # noqa: E402

import jmpm  # noqa: E402

jmpm.xla.tune()  # the step's XLA options, as the command line sets them (before the first computation)

if _cache != "0":  # (also where jax was imported before this file: its flags read the variables once)
    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture(scope="session")
def rng():
    import numpy as np

    return np.random.default_rng(20261214)


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop every compiled program after each test module.  One process compiling a few hundred XLA:CPU
    programs runs into the kernel's limit of memory mappings (vm.max_map_count, 65530 by default) and
    crashes inside the compiler (a segmentation fault in backend_compile_and_load, seen twice in full
    runs of this suite); tests that count recompilations do so within one test."""
    yield
    import gc

    jax.clear_caches()
    gc.collect()
