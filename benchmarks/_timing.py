"""Shared by the benchmarks: compile the time loop once, then time runs of the compiled program."""

import time

import jmpm

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def compile_and_run(scene, dtype=None, repeat=1):
    """Compile `scene`'s time loop (timed, `jmpm.compile_run`), run it `repeat` times.

    Returns:
        (final state, settlements, pore pressures, fields) of the last run, the `Model`, compile
        time [s] and the fastest run's wall time [s].
    """
    run = jmpm.compile_run(scene, dtype=dtype, check_stability=False)
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = run()
        walls.append(time.perf_counter() - t0)
    return out, run.model, run.compile_seconds, min(walls)
