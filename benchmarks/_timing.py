"""Shared by the benchmarks: compile the time loop once, then time runs of the compiled program."""

import importlib
import time

import jax

import jmpm

sim = importlib.import_module("jmpm.simulate")
step_mod = importlib.import_module("jmpm.step")


def compile_and_run(scene, dtype=None, repeat=1):
    """Compile `scene`'s time loop (timed), run it `repeat` times.

    Returns:
        (final state, settlements, pore pressures, fields) of the last run, the `Model`, compile
        time [s] and the fastest run's wall time [s].
    """
    model = jmpm.discretize(scene, dtype)
    p = jmpm.Params().resolve(scene.material, model.x0_p.dtype)
    s0 = step_mod.initial_state(p, model)
    t0 = time.perf_counter()
    compiled = sim._run.lower(p, model, s0).compile()
    t_compile = time.perf_counter() - t0
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(p, model, s0))
        walls.append(time.perf_counter() - t0)
    return out, model, t_compile, min(walls)
