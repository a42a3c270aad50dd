"""Running a scene: `simulate(params, scene) -> Result`, a run in chunks of frames
(`simulate_chunks`, for progress and run files) and a run compiled ahead of time (`compile_run`).
The time loop itself, its checks and its `Result` are `jmpm.run.engine`.

Compilation happens once per scene structure (grid, particle count, dt, save interval, ...);
changing `Params` values never recompiles.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import time

import jax
import jax.numpy as jnp
import numpy as np

from jmpm.discretisation import Model, Params, discretize
from jmpm.integrators.explicit import State
from jmpm.integrators.step import initial_state
from jmpm.problem.scene import ConfigError, Scene
from jmpm.run.engine import (  # noqa: F401  (the run's public names, read here too)
    MAX_STEPS,
    Result,
    SimulationError,
    checkpoint_plan,
    critical_dt,
    describe_status,
    footing_histories,
    frame_outputs,
    make_result,
    raise_on_status,
    raise_on_status_callback,
    resolve_dtype,
    run_model,
    simulate_cache_size,
    stable_dt,
    validate_run,
    with_initial_frame,
)
from jmpm.run.geostatic import settle_under_gravity
from jmpm.run.progress import RunProgress, describe_steps


def simulate(params: Params, scene: Scene, *, throw: bool = True, dtype=None, check_stability: bool = True,
             initial: State | None = None, max_steps: int | None = MAX_STEPS, progress: bool = False) -> Result:
    """Run a scene.

    Args:
        params: material parameters (`jmpm.Params`); None fields take the scene's values.  The
            values may be traced (`jax.grad`, `jax.jit`, `jax.vmap`) without recompiling.
        scene: the scene (`jmpm.scenes.*` or a `jmpm.Scene`).
        throw: raise `SimulationError` if any failure bit is set.  With concrete inputs the check is
            made on the host after the run, and under `jax.vmap` (without jit) once per failing
            member; under `jax.jit` it is a callback whose SimulationError reaches the caller wrapped
            in a `jax.errors.JaxRuntimeError` (on an accelerator it may only be printed).  For the
            same exception everywhere, pass throw=False, return `result.status` and call
            `jmpm.raise_on_status` on it (it names the failing members of a batch).
        dtype: None or "float64" (the default: `import jmpm` enables JAX's x64 mode), or "float32"
            for speed on accelerators (about twice the error on the columns).
            `Result.precision` says which one ran.
        check_stability: refuse a dt beyond the stability limit (`critical_dt`) before running (True);
            False runs it anyway (to measure the limit; an unstable run then fails with NaN).
        max_steps: refuse, before running, a run of more steps than this (default 10^6; None: no
            bound), naming what sets the count and what to change (`check_step_count`).
        initial: the state to start from (default the scene's initial state: at rest, with gravity
            the K0 state); e.g. `jmpm.settle_under_gravity(params, scene)` for sloping ground.
        progress: say on stderr, before the run, its step count, then how long compiling took, an
            estimate of the wall time after the first chunk of frames, and a bar over the frames
            (`jmpm.run.progress`).  The run then goes in chunks of frames (`simulate_chunks`): concrete
            values only, and a failure raises (throw=False is refused); the numbers are the same.

    Returns:
        `Result` with output times [s] (the first frame at t = 0), settlements [m], sensor pore
        pressures [kPa] and fields.

    Raises:
        ConfigError: parameters that cannot work (checked before running when concrete), e.g. dt
            beyond the stability limit or gamma*dt - k/g <= 0.
        SimulationError: the run failed; the message names the cause and what to change.
    """
    validate_run(params, scene, check_stability=check_stability, max_steps=max_steps)
    if isinstance(scene.dt, str):
        logging.getLogger("jmpm").info(scene.describe_time_step())
    model = discretize(scene, resolve_dtype(dtype))
    if any(isinstance(v, jax.core.Tracer) for v in jax.tree_util.tree_leaves(params)):
        # under jax.grad / jit / vmap: an unrolled time loop only lengthens compilation and the
        # reverse pass; unrolling is for plain forward runs
        model = dataclasses.replace(model, unroll=1)
    dt_ = model.x0_p.dtype
    p = params.resolve(scene, dt_)
    state0 = initial_state(p, model)
    if initial is None and scene.initial_state == "settled":
        initial = settle_under_gravity(params, scene, dtype=dtype)
    if initial is not None:
        same = jax.tree_util.tree_structure(initial) == jax.tree_util.tree_structure(state0) and all(
            np.shape(a) == np.shape(b) for a, b in zip(jax.tree_util.tree_leaves(initial), jax.tree_util.tree_leaves(state0)))
        if not same:
            raise ConfigError("initial is not a state of this scene (another grid, bodies or law): make it with "
                              "jmpm.settle_under_gravity(params, scene) for the same scene")
        state0 = jax.tree_util.tree_map(lambda a, b: jnp.asarray(a, b.dtype), initial, state0)
    if progress:
        return _simulate_with_progress(params, scene, state0, dtype, throw, check_stability, max_steps)
    final, first, settle, pp, reports, fields = run_model(p, model, state0)
    result = make_result(scene, final, with_initial_frame(first, (settle, pp, reports, fields)), dt_)
    if throw:
        if isinstance(final.status, jax.core.Tracer) or isinstance(final.max_residual, jax.core.Tracer):
            jax.debug.callback(functools.partial(raise_on_status_callback, integrator=scene.integrator.kind),
                               final.status, final.max_residual)
        else:
            raise_on_status_callback(final.status, final.max_residual, scene.integrator.kind)
    return result


def _simulate_with_progress(params, scene, state0, dtype, throw, check_stability, max_steps) -> Result:
    """`simulate(..., progress=True)`: the run in chunks of frames with `RunProgress`, its chunks joined."""
    if not throw:
        raise ConfigError("simulate(progress=True) raises on a failure: pass throw=True (the default), or "
                          "progress=False to get the failed run's result")
    if any(isinstance(v, jax.core.Tracer) for v in jax.tree_util.tree_leaves(params)):
        raise ConfigError("simulate(progress=True) needs concrete parameter values (not under jax.grad, jit or vmap)")
    shown = RunProgress(scene)
    shown.say(f"{scene.name}: {describe_steps(scene)}, {scene.n_frames} frames")
    chunks = []
    try:
        for chunk in simulate_chunks(params, scene, max(1, scene.n_frames // 10), dtype=dtype, state=state0,
                                     max_steps=max_steps, check_stability=check_stability, on_compiled=shown.compiled):
            chunks.append(chunk)
            shown.chunk(chunk)
    finally:
        shown.close()
    join = lambda *parts: jnp.concatenate([jnp.asarray(a) for a in parts], axis=0)  # noqa: E731
    frames = [(c["settlements"], c["pore_pressure"], c["boundary"], c["fields"]) for c in chunks]
    return make_result(scene, chunks[-1]["state"], jax.tree_util.tree_map(join, *frames), resolve_dtype(dtype))


@dataclasses.dataclass
class CompiledRun:
    """A scene's time loop compiled ahead of time (`compile_run`), for timing the run alone.

    Attributes: scene, params (resolved), model, compile_seconds.  Calling it runs the compiled
    program from the initial state and returns (final `State`, settlements, pore pressures, fields)
    of the computed frames (after t = 0), blocked until ready.
    """

    scene: Scene
    params: Params
    model: Model
    compile_seconds: float
    _compiled: object
    _state0: State

    def __call__(self):
        final, _, settle, pp, _, fields = jax.block_until_ready(self._compiled(self.params, self.model, self._state0))
        return final, settle, pp, fields


def compile_run(scene: Scene, params: Params | None = None, *, dtype=None, check_stability: bool = True) -> CompiledRun:
    """Compile `scene`'s time loop without running it (benchmarks: compile time and run time apart).

    Args:
        scene, params (default `Params()`), dtype, check_stability: as for `simulate`.
    """
    params = params or Params()
    validate_run(params, scene, check_stability=check_stability)
    model = discretize(scene, resolve_dtype(dtype))
    p = params.resolve(scene, model.x0_p.dtype)
    s0 = initial_state(p, model)
    t0 = time.perf_counter()
    compiled = run_model.lower(p, model, s0).compile()
    return CompiledRun(scene, p, model, time.perf_counter() - t0, compiled, s0)


def simulate_chunks(params: Params, scene: Scene, frames_per_chunk: int = 50, *, dtype=None, state: State | None = None,
                    first_frame: int = 0, max_steps: int | None = MAX_STEPS, check_stability: bool = True,
                    on_compiled=None, initial_frame_alone: bool = False):
    """Run a scene in chunks of output frames, yielding each chunk as soon as it is done.

    The same compiled program serves every full chunk (only the last, shorter chunk compiles
    again), so progress can be reported and results written without slowing the step.  The first
    chunk carries the frame at t = 0 in front of its computed frames, or with
    `initial_frame_alone` is that frame alone, yielded before any step is taken or compiled (what
    `jmpm run` writes: a run stopped during its first chunk still holds its t = 0 frame).  Each
    program is compiled ahead of its first chunk, so that the compilation and the steps are timed apart.

    Args:
        params, scene: as for `simulate` (concrete parameter values).
        frames_per_chunk: output frames per chunk.
        dtype: as for `simulate`.
        state: a `State` to continue from (e.g. a checkpoint); default the initial state.
        first_frame: index of the first frame to compute (with `state`: the frames already done,
            the t = 0 frame included).
        max_steps, check_stability: as for `simulate`.
        on_compiled: called with the seconds [s] each compilation took, before its chunk runs.
        initial_frame_alone: yield the t = 0 frame as a chunk of its own (with `first_frame` 0).

    Yields:
        dict(times, settlements, pore_pressure, footing_force, footing_settlement, boundary (the
        contributions' reports, as `Result.boundary`), fields, state, frames_done, steps_before and
        steps (the step count before the chunk and the steps it took), compile_seconds and
        run_seconds [s]) per chunk.

    Raises:
        ConfigError, SimulationError: as `simulate` (checked after every chunk).
    """
    validate_run(params, scene, max_steps=max_steps, check_stability=check_stability)
    dtype = resolve_dtype(dtype)
    frames_per_chunk = max(1, int(frames_per_chunk))
    done = int(first_frame)
    p = None
    programs = {}  # the compiled time loop of each chunk length and input types
    # one model of the whole run, cut to each chunk's intervals: its graded steps (`Model.dt_steps`) are
    # indexed by the step count from t = 0 (a model of each chunk's length alone restarted the schedule,
    # and past the first chunk its steps were empty)
    whole = discretize(scene, dtype)
    while done < scene.n_frames:
        n = min(frames_per_chunk, scene.n_frames - max(done, 1))  # output intervals computed in this chunk
        model = dataclasses.replace(whole, n_intervals=n)
        if p is None:
            p = params.resolve(scene, model.x0_p.dtype)
            if state is None and scene.initial_state == "settled":
                state = settle_under_gravity(params, scene, dtype=dtype)
            elif state is None:
                state = initial_state(p, model)
        if done == 0 and initial_frame_alone:
            frame = jax.tree_util.tree_map(lambda a: a[None], jax.jit(frame_outputs)(p, model, state))
            yield _chunk(np.zeros(1), frame, state, 1, steps_before=int(state.step), steps=0, compile_seconds=0.0,
                         run_seconds=0.0)
            done = 1
            continue
        program, compile_seconds = _program(programs, p, model, state)
        if compile_seconds and on_compiled is not None:
            on_compiled(compile_seconds)
        steps_before = int(state.step)
        t0 = time.perf_counter()
        state, first, settle, pp, reports, fields = jax.block_until_ready(program(p, model, state))
        run_seconds = time.perf_counter() - t0
        raise_on_status_callback(state.status, state.max_residual, scene.integrator.kind)
        if done == 0:  # the first chunk also carries the frame at t = 0
            settle, pp, reports, fields = with_initial_frame(first, (settle, pp, reports, fields))
            n += 1
        times = scene.output_interval * np.arange(done, done + n, dtype=float)
        done += n
        yield _chunk(times, (settle, pp, reports, fields), state, done, steps_before=steps_before,
                     steps=int(state.step) - steps_before, compile_seconds=compile_seconds, run_seconds=run_seconds)


def _chunk(times, frames, state, done, **timing) -> dict:
    """A chunk of `simulate_chunks` from the frame outputs (settle, pp, reports, fields) of its
    frames, with its step counts and timings."""
    settle, pp, reports, fields = frames
    force, settlement = footing_histories(reports, settle)
    return dict(times=times, settlements=np.asarray(settle), pore_pressure=np.asarray(pp),
                footing_force=np.asarray(force), footing_settlement=np.asarray(settlement),
                boundary=jax.tree_util.tree_map(np.asarray, reports),
                fields={k: np.asarray(v) for k, v in fields.items()}, state=state, frames_done=done, **timing)


def _program(programs: dict, p, model: Model, state: State):
    """The compiled time loop for these inputs (from `programs`, or compiled now and kept there) and the
    seconds its compilation took (0 when it was kept)."""
    key = (model.n_intervals, jax.tree_util.tree_structure(state),
           tuple((np.shape(a), jnp.result_type(a), getattr(a, "weak_type", False)) for a in jax.tree_util.tree_leaves(state)))
    if key in programs:
        return programs[key], 0.0
    t0 = time.perf_counter()
    programs[key] = run_model.lower(p, model, state).compile()
    return programs[key], time.perf_counter() - t0


__all__ = ["simulate", "simulate_cache_size", "Result", "SimulationError", "stable_dt", "critical_dt",
           "describe_status", "validate_run", "compile_run", "CompiledRun", "raise_on_status", "simulate_chunks"]
