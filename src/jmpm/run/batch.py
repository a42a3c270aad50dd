"""Many runs of one scene at once: `simulate_batch(params, scene) -> Result` with a batch axis.

A calibration with several starts, a sensitivity map over (k, E) or a Monte Carlo study runs the
same scene with different soil values.  The scene's structure (grid, points, dt, outputs) fixes
the compiled program; the values are its inputs, so one program serves the whole batch:
`jax.vmap` of the time loop over the parameter values, compiled once, the members computed side
by side, in chunks on a CPU (``chunk``, `default_chunk`).  A step's cost is per-point work, not a
fixed overhead a batch could share, so on one CPU device a batch gains little over runs one after
another (chunks of a few members keep the working set in cache, `CPU_CHUNK_POINTS`); the speed-up
comes from the devices (`benchmarks/batch.py` and the performance page measure it).

The batch is split across the available devices (`jax.devices()`, or `devices=`) with
`jax.sharding`: a one-dimensional mesh with the axis ``"batch"``, each device running its slice.
The result's arrays stay on the devices, sharded along their first axis (`jax.Array`); nothing is
gathered to the host until it is read.  On one CPU host `XLA_FLAGS=--xla_force_host_platform_device_count=N`
(set before JAX starts) gives N devices.  Several hosts: start every process with
`jax.distributed.initialize(...)` first (README, "Batches"); `jax.devices()` then lists the
devices of all of them and the same call splits the batch over all.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jmpm.discretisation import Params, discretize
from jmpm.integrators.step import initial_state
from jmpm.problem.scene import ConfigError, Scene
from jmpm.run.engine import (  # noqa: F401  (result_member: also this module's name)
    Result,
    SimulationError,
    make_result,
    raise_on_status,
    resolve_dtype,
    result_member,
    run_model,
    validate_run,
)
from jmpm.run.geostatic import settle_under_gravity

BATCH_AXIS = "batch"


def batch_size(params: Params) -> int:
    """The number of members of a batched `Params`: the common length of its fields' first axis
    (fields that are scalars or None are the same for every member).

    Raises:
        ConfigError: fields with different leading lengths, or no field with a batch axis.
    """
    sizes = {}
    for path, leaf in jax.tree_util.tree_leaves_with_path(params):
        if np.ndim(leaf) > 0:
            sizes[jax.tree_util.keystr(path)] = int(np.shape(leaf)[0])
    if not sizes:
        raise ConfigError("simulate_batch needs params with a batch axis: e.g. jmpm.Params(E=np.array([4e3, 5e3])) "
                          "(for one run use jmpm.simulate)")
    if len(set(sizes.values())) > 1:
        listed = ", ".join(f"params{k}: {n}" for k, n in sizes.items())
        raise ConfigError(f"the fields of a batch must have the same leading length (members): {listed}")
    return next(iter(sizes.values()))


def member(params: Params, i: int) -> Params:
    """Member i of a batched `Params` (fields without a batch axis are shared)."""
    return jax.tree_util.tree_map(lambda v: v[i] if np.ndim(v) > 0 else v, params)


def _broadcast(params: Params, n: int) -> Params:
    """Every field with the batch axis, (n, ...)."""
    return jax.tree_util.tree_map(
        lambda v: jnp.asarray(v) if np.ndim(v) > 0 else jnp.broadcast_to(jnp.asarray(v), (n,)), params)


def batch_sharding(devices=None) -> NamedSharding:
    """The sharding of a batch's leading axis over `devices` (default all, `jax.devices()`)."""
    devs = list(jax.devices() if devices is None else devices)
    if not devs:
        raise ConfigError("simulate_batch: no devices to run on")
    return NamedSharding(Mesh(np.array(devs), (BATCH_AXIS,)), PartitionSpec(BATCH_AXIS))


def _replicated(sharding: NamedSharding) -> NamedSharding:
    return NamedSharding(sharding.mesh, PartitionSpec())


# members computed side by side on a CPU device: together about this many material points.  With all
# members of a small scene side by side, XLA spreads the step's mid-size kernels over the cores and
# the hand-offs cost more than they give; chunks of about 640 points (seed_column, 80 points:
# 8 members) are the fastest on `benchmarks/batch.py`.  Members of more than half this many points
# gain nothing from chunks and run all side by side.
CPU_CHUNK_POINTS = 640


def default_chunk(n_points: int, n_local: int, platform: str) -> int:
    """Members a device computes side by side (`simulate_batch`'s ``chunk``): all of its `n_local`
    on an accelerator, on a CPU as many as make about `CPU_CHUNK_POINTS` material points (all of
    them when fewer than two members would)."""
    if platform != "cpu":
        return n_local
    k = CPU_CHUNK_POINTS // max(n_points, 1)
    return n_local if k < 2 else min(k, n_local)


def _in_chunks(f, xs, chunk: int):
    """``jax.vmap(f)(xs)`` computed `chunk` members at a time (a `lax.map` over the chunks, the
    remainder vmapped on its own); the same numbers.  (`jax.lax.map`'s own ``batch_size`` fails on
    zero-sized state fields.)"""
    n = jax.tree_util.tree_leaves(xs)[0].shape[0]
    if chunk >= n:
        return jax.vmap(f)(xs)
    k, full = n // chunk, n // chunk * chunk
    head = jax.tree_util.tree_map(lambda a: a[:full].reshape((k, chunk) + a.shape[1:]), xs)
    out = jax.tree_util.tree_map(lambda a: a.reshape((full,) + a.shape[2:]), jax.lax.map(jax.vmap(f), head))
    if full == n:
        return out
    tail = jax.vmap(f)(jax.tree_util.tree_map(lambda a: a[full:], xs))
    return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), out, tail)


@functools.partial(jax.jit, static_argnames=("chunk", "mesh"))
def _run_batch(params, model, state0, chunk: int, mesh: Mesh):
    def local(params, state0, model):  # one device's members: chunks of `chunk` side by side, in turn
        # the step counter is the same for every member: kept unbatched, the step's conditionals on
        # it (`jmpm.kernels.fusion.materialise`, the graded implicit steps) stay conditionals, not selects
        step = state0.step[0]

        def one(member):
            p, s = member
            return run_model(p, model, dataclasses.replace(s, step=step))

        return _in_chunks(one, (params, state0), chunk)

    spec = PartitionSpec(BATCH_AXIS)
    return jax.shard_map(local, mesh=mesh, in_specs=(spec, spec, PartitionSpec()), out_specs=spec)(params, state0, model)


def _pad(tree, n_pad: int):
    """Repeat the last member n_pad times (the mesh needs a batch divisible by its devices)."""
    if n_pad == 0:
        return tree
    return jax.tree_util.tree_map(lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], n_pad, axis=0)]), tree)


def simulate_batch(params: Params, scene: Scene, *, throw: bool = True, dtype=None, check_stability: bool = True,
                   devices=None, chunk: int | None = None) -> Result:
    """Run `scene` once per member of a batch of parameter values, all in one compiled program.

    Args:
        params: `jmpm.Params` whose fields carry a leading batch axis, e.g.
            ``jmpm.Params(k=np.array([1e-5, 2e-5, 4e-5]), E=np.full(3, 4350.0))``; a scalar or None
            field is the same for every member.
        scene: the scene (one structure for the whole batch).
        throw: raise `SimulationError` after the run if any member failed; the error names the
            members and carries the whole batch's result as ``error.result`` (nothing computed is
            lost).  throw=False returns it with per-member `Result.status` instead.
        dtype, check_stability: as for `jmpm.simulate`; each member's values are checked before
            anything runs (the message names the member).
        devices: the devices to split the batch over (default `jax.devices()`): the batch is
            padded to a multiple of their number by repeating its last member, and the padding is
            dropped from the result.
        chunk: members a device computes side by side (vmapped); its other members follow in
            turn, `chunk` at a time (`jax.lax.map`).  Default (`default_chunk`): all on an
            accelerator; on a CPU as many as make ~640 material points, so that a step's values
            stay in the caches (seed_column, 80 points: 8 members; 320 points or more: all).

    Returns:
        `Result` whose arrays have the batch axis first (settlements (n_batch, n_frames, n_gauges),
        pore_pressure, footing histories, fields, status (n_batch,), max_residual, final) and are
        sharded across the devices along it; `times` (n_frames,) is the batch's common clock.
        `result.member(i)` is member i as the `Result` of a single run.  Each member equals its
        single `jmpm.simulate` run (same program, same arithmetic, to round-off).

    Raises:
        ConfigError: a member's values that cannot work (named), fields of different batch lengths.
        SimulationError: (with throw) a member failed; ``error.result`` holds the batch.
    """
    if not isinstance(scene, Scene):
        raise ConfigError(f"scene must be a jmpm.Scene, got {type(scene).__name__}")
    if not isinstance(params, Params):
        raise ConfigError(f"params must be a jmpm.Params, got {type(params).__name__}")
    n = batch_size(params)
    for i in range(n):
        try:
            validate_run(member(params, i), scene, check_stability=check_stability)
        except ConfigError as e:
            raise ConfigError(f"batch member {i}: {e}") from None
    model = discretize(scene, resolve_dtype(dtype))
    fdt = model.x0_p.dtype
    p = jax.vmap(lambda q: q.resolve(scene, fdt))(_broadcast(params, n))
    if scene.initial_state == "settled":
        state0 = jax.vmap(lambda q: settle_under_gravity(q, scene, dtype=dtype))(_broadcast(params, n))
    else:
        state0 = jax.vmap(initial_state, in_axes=(0, None))(p, model)
    sharding = batch_sharding(devices)
    n_dev = sharding.mesh.devices.size
    n_pad = (-n) % n_dev
    p, state0 = _pad(p, n_pad), _pad(state0, n_pad)
    p, state0 = jax.device_put((p, state0), sharding)
    # reverse mode's memory plan counts every member's kept states (`jmpm.run.simulate.checkpoint_plan`)
    model = jax.device_put(dataclasses.replace(model, batch_members=n + n_pad), _replicated(sharding))
    n_local = (n + n_pad) // n_dev
    if chunk is None:
        chunk = default_chunk(int(model.x0_p.shape[0]), n_local, sharding.mesh.devices.flat[0].platform)
    elif not (isinstance(chunk, (int, np.integer)) and chunk >= 1):
        raise ConfigError(f"simulate_batch: chunk must be a whole number of members >= 1, got {chunk!r}")
    final, first, settle, pp, reports, fields = _run_batch(p, model, state0, chunk=min(int(chunk), n_local),
                                                           mesh=sharding.mesh)
    if n_pad:
        final, first, settle, pp, reports, fields = jax.tree_util.tree_map(
            lambda a: a[:n], (final, first, settle, pp, reports, fields))
    # the t = 0 frame in front, per member: (n, 1 + n_intervals, ...)
    frames = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[:, None], b], axis=1), first,
                                    (settle, pp, reports, fields))
    result = make_result(scene, final, frames, fdt)
    if throw and isinstance(result.status, jax.core.Tracer):  # under jax.grad / jit: checked in the graph
        jax.debug.callback(functools.partial(raise_on_status, integrator=scene.integrator.kind), result.status)
    elif throw:
        status = result.status
        if not status.is_fully_addressable:  # several processes: every one sees the whole batch's bits
            from jax.experimental import multihost_utils  # only a multi-process run needs it

            status = multihost_utils.process_allgather(status, tiled=True)
        try:
            raise_on_status(status, integrator=scene.integrator.kind)
        except SimulationError as e:
            e.result = result
            raise
    return result



__all__ = ["simulate_batch", "batch_size", "member", "batch_sharding", "result_member", "default_chunk"]
