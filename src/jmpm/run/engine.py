"""The compiled time loop of a discretised scene and what it returns: `run_model` (two nested
`lax.scan`s, the outer one over output frames, the inner one over the `save_every` steps of a
frame; outputs are computed on output frames only), the `Result` of a run, the checks made before
a run (`validate_run`) and after it (`raise_on_status`).

Reverse mode (`jax.grad` through `simulate`) rebuilds each step's intermediate values from the
step's state while its cotangent is formed (the step is a `jax.checkpoint`; its pressure solution
is kept with the state, so the rebuilt step skips the solve, CG or direct).  What the forward pass keeps is
the scene's ``adjoint=jmpm.Checkpoint(plan=...)`` (`checkpoint_plan`):

* "steps": every step's state.  The backward pass then costs the forward pass, each step once
  more, and the transposed steps; memory: steps x state.
* "frames": the state at each output frame (the frame is a `jax.checkpoint` too).  The backward
  pass runs a frame again to recover its step states, then each step: one forward pass more.
  Memory: frames x state + one frame's step states.
* "auto" (the default): "steps" if the kept states fit in `Checkpoint.memory_mib`
  (1 GiB), else "frames".

A step's intermediates are rebuilt rather than kept: on the CPU, writing them into stacked
buffers step by step costs more than recomputing them, and so does keeping the points' supports.
Under a user's own `jax.vmap` of `simulate` the budget counts one member: `jmpm.simulate_batch`
counts them all.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jmpm.discretisation import Model, Params, activation_weights, gimp_volumes, presence, with_weights
from jmpm.integrators import status as status_bits
from jmpm.integrators.explicit import State, sealed_cells, time_after
from jmpm.integrators.step import step
from jmpm.kernels.pytree import pytree, static
from jmpm.kernels.shape import support
from jmpm.kernels.transfer import pieces_to_cells
from jmpm.laws.base import saved_fields
from jmpm.problem.scene import ConfigError, Scene
from jmpm.problem.units import pick_time_unit
from jmpm.solvers.pressure import PRESSURE_SOLUTION, sample_cell_field


class SimulationError(RuntimeError):
    """The run failed (NaN, unstable step, CG not converged, ...); the message says what to change."""


def critical_dt(scene: Scene, params: Params | None = None) -> float:
    """Stability limit dt_crit [s] of the scene's integrator for its grid and material (`params`
    values where given)."""
    vals = _concrete_values(params or Params(), scene)
    if vals is None:
        raise ConfigError("critical_dt needs concrete parameter values (it is a host-side number)")
    return scene.stability_limit(vals)


def stable_dt(scene: Scene, params: Params | None = None) -> float:
    """A safe time step [s]: `Explicit.safety` x the stability limit (`critical_dt`); inf for the
    implicit integrator, which has no stability limit."""
    limit = critical_dt(scene, params)
    return limit if scene.integrator.implicit else scene.integrator.safety * limit


def _concrete_values(params: Params, scene: Scene) -> list[dict] | None:
    """Parameter values as floats (the scene's where None), one dict per material of the scene
    (`Scene.materials`), or None when any is traced."""
    out = []
    for i, filled in enumerate(params.filled_all(scene)):
        vals = {}
        for n, v in filled.items():
            if isinstance(v, jax.core.Tracer):
                return None
            try:
                vals[n] = float(v)
            except (jax.errors.ConcretizationTypeError, TypeError):
                if np.ndim(v) == 0:
                    raise ConfigError(f"{_prefix(i)}{n} must be a number, got {v!r}") from None
                return None  # a batch of values (under vmap or given as an array): checked in the graph
        out.append(vals)
    return out


def _prefix(i: int) -> str:
    """How messages name the values of material i."""
    return "params." if i == 0 else f"params.materials[{i}]."


@pytree
class Result:
    """Output of `simulate`.

    Attributes:
        times: (n_frames,) output times [s]: 0, output_interval, ..., t_end (the first frame is
            the initial state, before any load acts).
        settlements: (n_frames, n_gauges) settlement of each gauge [m, positive downward].
        pore_pressure: (n_frames, n_sensors) excess pore pressure at the sensors [kPa,
            compression positive], columns in the order of `scene.sensors`.
        boundary: {name: {key: (n_frames, ...)}} what each boundary contribution reports at each
            frame (`jmpm.Boundary.report`; the rigid footings' "force" and "settlement" under
            "footings": `footing_force`, `footing_settlement`).
        fields: dict of per-frame particle fields when `scene.output.save_fields` (positions "x" [m],
            displacement "u" [m], velocity "velocity" [m/s], pressure "p" [kPa], effective stress "sigma" (xx, yy, xy, zz)
            [kPa], volume "vol" [m2], deformation gradient "F", the cell pressure "p_cell" [kPa], and
            the state variables the law declares saved (`jmpm.laws.base.saved_fields`: an
            elasto-plastic law's "plastic_strain" (xx, yy, xy, zz) and "eq_plastic_strain" [-],
            Cam-Clay's preconsolidation pressure "pc" [kPa]); else empty.
        status: int failure bits (0 = fine).  max_residual: largest relative CG residual.
        final: the solver `State` at the end (for restarts and inspection).
        scene: the scene that was run.
        precision: "float64" or "float32", the floating-point type the run computed in.
    """

    times: jnp.ndarray
    settlements: jnp.ndarray
    pore_pressure: jnp.ndarray
    boundary: dict
    fields: dict
    status: jnp.ndarray
    max_residual: jnp.ndarray
    final: State
    scene: Scene = static()
    precision: str = static(default="float64")

    @property
    def cg_iterations_per_step(self) -> float:
        """Mean CG iterations of the pressure solve per step (0 for a dry scene)."""
        return float(self.final.cg_iterations) / max(int(self.final.step), 1)

    @property
    def max_cg_iterations(self) -> int:
        """The most CG iterations any step needed."""
        return int(self.final.max_cg_iterations)

    @property
    def footing_force(self) -> jnp.ndarray:
        """(n_frames, n_footings) vertical force of each rigid footing on the soil [kN per metre out of
        plane, compression positive], of the modelled part (a half model gives half): the mean over the
        output interval before each frame (``boundary["footings"]["force"]``; (n_frames, 0) without footings)."""
        return footing_histories(self.boundary, self.settlements)[0]

    @property
    def footing_settlement(self) -> jnp.ndarray:
        """(n_frames, n_footings) settlement of each footing [m, positive downward]
        (``boundary["footings"]["settlement"]``)."""
        return footing_histories(self.boundary, self.settlements)[1]

    @property
    def settlement(self) -> jnp.ndarray:
        """(n_frames,) settlement of the scene's first gauge [m, positive downward]."""
        return first_gauge(self.settlements, self.scene)

    @property
    def failed(self):
        """True where the run failed: a bool, or per member for a batched (vmapped) result."""
        return np.asarray(self.status) != 0

    def member(self, i: int) -> Result:
        """Member i of a batched result (`jmpm.simulate_batch`) as the `Result` of one run."""
        return result_member(self, i)

    def times_in(self, unit: str = "auto") -> np.ndarray:
        """The output times in `unit` ("s", "min", "h", "day", "year"; "auto": the unit
        `jmpm.problem.units.pick_time_unit` chooses for the run's length)."""
        return np.asarray(self.times) / pick_time_unit(float(self.scene.t_end), unit)[1]

    def raise_if_failed(self) -> None:
        """`raise_on_status` on this result (names the failing members of a batch)."""
        raise_on_status(self.status, self.max_residual, self.scene.integrator)

    def to_xarray(self, *, fields: bool = True):
        """This result as an `xarray.Dataset` with named dimensions, units and sign conventions
        (`jmpm.io.tables.to_xarray`; a batch gets a "member" dimension)."""
        from jmpm.io import tables  # jmpm.io (h5py, meshio) and xarray/pandas (the `tables` extra) load only when asked

        return tables.to_xarray(self, fields=fields)

    def to_dataframe(self):
        """The histories (settlements, sensor pressures, footings) as a `pandas.DataFrame` indexed by
        time [s], units in the column names (`jmpm.io.tables.to_dataframe`; one run, not a batch)."""
        from jmpm.io import tables  # jmpm.io (h5py, meshio) and xarray/pandas (the `tables` extra) load only when asked

        return tables.to_dataframe(self)


def first_gauge(settlements, scene):
    """The first gauge's column, or a clear error for a scene without gauges."""
    if settlements.shape[-1] == 0:
        raise ConfigError(f"scene {scene.name!r} has no settlement gauge: add one, e.g. "
                          "gauges=(jmpm.SettlementGauge(x0, x1),), or read result.settlements (frames x 0)")
    return settlements[..., 0]


def _pressure_reader(model: Model, state: State):
    """f(x (n, 2) [m]) -> (n,) the excess pore pressure [kPa] at points of the state's configuration,
    reconstructed from its cells with their boundaries (`sample_cell_field`)."""
    x_p = model.x0_p + state.u_p
    sup = support(model.shape_functions, model.spec, x_p, state.F_p, *gimp_volumes(model, x_p, state.vol_p))
    vol = with_weights(state.vol_p, presence(activation_weights(model, time_after(model, state))))  # (stages: in place)
    active = pieces_to_cells(model.spec, sup, vol[:, None] * sup.frac) > 0
    drained = tuple(d or o for d, o in zip(model.drained, model.open_walls))
    sealed = sealed_cells(model, state)
    return lambda x: sample_cell_field(model.spec, drained, state.p_E, active, x, sealed)


def frame_outputs(params: Params, model: Model, state: State):
    x_t = model.x0_t + state.u_t
    settle = 0.0 - model.gauge_w @ state.u_t[:, 1] if model.gauge_w.shape[0] else jnp.zeros((0,), x_t.dtype)
    carried = {c.name: c.sensor_points(model, state.boundary[c.name], time_after(model, state)) for c in model.boundary}
    carried = {k: v for k, v in carried.items() if v is not None}
    pp = jnp.zeros((0,), x_t.dtype)
    reports = {c.name: c.report(model, state.boundary[c.name]) for c in model.boundary}
    if model.sensor_t.shape[0] or carried:
        read = _pressure_reader(model, state)
        if model.sensor_t.shape[0]:
            pp = read(x_t[model.sensor_t])
        for name, x in carried.items():
            reports[name] = dict(reports[name], pore_pressure=read(x))
    fields = {}
    if model.save_fields:
        fields = dict(
            x=model.x0_p + state.u_p, u=state.u_p, velocity=state.v_p, p=state.p_p, sigma=state.sigma_p,
            vol=state.vol_p, F=state.F_p, p_cell=state.p_E
        )
        # the law's per-particle state it declares saved (plastic strains, Cam-Clay's p_c)
        fields.update({k: state.law[k] for k in saved_fields(model.law)})
    # a failed run's outputs are NaN from the frame of the failure on, never a frozen last value that a
    # batch or a calibration could take for an answer (the state itself stays in `Result.final`)
    failed = state.status != 0

    def nan_if_failed(a):
        return jnp.where(failed, jnp.nan, a) if jnp.issubdtype(a.dtype, jnp.floating) else a

    return jax.tree_util.tree_map(nan_if_failed, (settle, pp, reports, fields))


def checkpoint_plan(model: Model, state0: State) -> tuple[str, float]:
    """Reverse mode's checkpointing of the time loop (module docstring): ("steps" or "frames", the
    memory [MiB] the kept states take), from `model.adjoint` (`jmpm.Checkpoint`) and its memory budget; the
    states of a batch's members (`model.batch_members`) count together."""
    state_bytes = sum(math.prod(np.shape(a)) * jnp.dtype(a.dtype).itemsize for a in jax.tree_util.tree_leaves(state0))
    steps = model.save_every * model.n_intervals
    frames = model.n_intervals
    mib = lambda n: n * state_bytes * model.batch_members / 2**20  # noqa: E731
    plan = model.adjoint.plan
    if plan == "auto":
        plan = "steps" if mib(steps) <= model.adjoint.memory_mib else "frames"
    return plan, (mib(steps) if plan == "steps" else mib(frames + model.save_every))


_KEEP_PRESSURE = jax.checkpoint_policies.save_only_these_names(PRESSURE_SOLUTION)


@jax.jit
def run_model(params: Params, model: Model, state0: State):
    # reverse mode: a step's intermediates are rebuilt from its state and pressure solution
    @functools.partial(jax.checkpoint, policy=_KEEP_PRESSURE)
    def one_step(state, _):
        return step(params, model, state), None

    def one_frame(state):
        state = dataclasses.replace(state, boundary={c.name: c.frame_start(state.boundary[c.name])
                                                     for c in model.boundary})
        state, _ = jax.lax.scan(one_step, state, None, length=model.save_every, unroll=model.unroll)
        return state

    if checkpoint_plan(model, state0)[0] == "frames":
        one_frame = jax.checkpoint(one_frame)

    def frame(state, _):
        state = one_frame(state)
        return state, frame_outputs(params, model, state)

    final, (settle, pp, reports, fields) = jax.lax.scan(frame, state0, None, length=model.n_intervals)
    # the outputs of the state the loop started from (the frame at t = 0 of a run from rest), in the
    # same program: no second compilation for it
    return final, frame_outputs(params, model, state0), settle, pp, reports, fields


def make_result(scene: Scene, final: State, frames, dtype) -> Result:
    """The `Result` of a run's final state and its frame outputs (settlements, sensor pressures,
    boundary reports, fields), the t = 0 frame included; batched or not."""
    settle, pp, reports, fields = frames
    return Result(
        times=jnp.asarray(scene.frame_times, dtype=dtype),
        settlements=settle,
        pore_pressure=pp,
        boundary=reports,
        fields=fields,
        status=final.status,
        max_residual=final.max_residual,
        final=final,
        scene=scene,
        precision=jnp.dtype(dtype).name,
    )


def footing_histories(reports, settle):
    """(force, settlement) (..., n_frames, n_footings) of the rigid footings' frame reports (`Footings.report`),
    empty (..., n_frames, 0) where the scene has none (`settle`: the frames' settlements, for the shape)."""
    if "footings" in reports:
        return reports["footings"]["force"], reports["footings"]["settlement"]
    empty = jnp.zeros(settle.shape[:-1] + (0,), settle.dtype)
    return empty, empty


def with_initial_frame(first, rest):
    """Frame outputs with the t = 0 frame (`first`, unbatched) in front of the scanned ones."""
    return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b], axis=0), first, rest)


def simulate_cache_size() -> int:
    """Number of compiled programs of the time loop (for tests that count recompilations)."""
    return run_model._cache_size()


def describe_status(status: int, integrator="explicit") -> str:
    """The failure bits in `status`, each with its cause and the fix that helps with `integrator`
    ("explicit", "implicit", or a `jmpm.Explicit` / `jmpm.Implicit`; `jmpm.integrators.status`)."""
    return status_bits.describe(status, integrator)


MAX_STEPS = 10**6  # the default bound of `validate_run`'s step count


def check_step_count(scene: Scene, max_steps: int | None = MAX_STEPS) -> None:
    """Refuse a run of more than `max_steps` steps (None: no bound) before it starts, naming the
    count, what sets it and what to change: a run that would sit for hours is far more often a
    wrong dt or integrator than an intended one.

    Raises:
        ConfigError: the count, dt and t_end, and the fix for the scene's integrator.
    """
    if max_steps is None:
        return
    n = scene.n_steps_taken
    if n <= max_steps:
        return
    if scene.integrator.implicit:
        fix = ("take larger steps: a larger dt, or dt = 'auto' with a lower Implicit.steps_per_consolidation_time "
               "(the default step is set by the most permeable material)")
    else:
        fix = ("the explicit step is bound by its stability limit: for consolidation over long times use "
               "integrator = jmpm.Implicit() (no stability limit), or larger cells")
    raise ConfigError(f"the run takes {n:,} steps (dt = {scene.time_step:.4g} s up to t_end = {scene.t_end:.6g} s), "
                      f"more than max_steps = {max_steps:,}: {fix}; or pass max_steps=None (jmpm run: "
                      "--max-steps 0) to run it anyway")


def validate_run(params: Params, scene: Scene, *, check_stability: bool = True,
                 max_steps: int | None = MAX_STEPS) -> None:
    """Refuse, before anything is compiled or written, a run that cannot work: parameter values
    outside their ranges (the message names the field), gamma*dt - k/g <= 0, (with
    `check_stability`) a dt beyond the stability limit (`critical_dt`), or more than `max_steps`
    steps (`check_step_count`; None: no bound).  Traced parameters are left to the status bits of
    the run itself.

    Raises:
        ConfigError: naming the value and what to use instead.
    """
    if not isinstance(scene, Scene):
        raise ConfigError(f"scene must be a jmpm.Scene, got {type(scene).__name__}")
    _validate_values(params, scene, check_stability)
    check_step_count(scene, max_steps)  # last: a run that cannot work at all says so first


def _validate_values(params: Params, scene: Scene, check_stability: bool) -> None:
    """`validate_run`'s checks of the parameter values, the pressure system and the stability limit."""
    if not isinstance(params, Params):
        raise ConfigError(f"params must be a jmpm.Params, got {type(params).__name__}")
    all_vals = _concrete_values(params, scene)
    if all_vals is None:
        return  # traced: the in-graph status bits take over
    for i, vals in enumerate(all_vals):
        for name, v in vals.items():
            if not math.isfinite(v):
                raise ConfigError(f"{_prefix(i)}{name} = {v} is not finite")
        type(scene.materials[i]).check_values(vals, _prefix(i))  # the rules its law declares
    dt, gamma = scene.time_step, scene.integrator.gamma
    k_max = max(v["k"] for v in all_vals)
    c = gamma * dt - k_max / scene.g
    if c <= 0 and scene.water and isinstance(scene.dt, str):
        raise ConfigError(
            f"dt='auto' found no step: the stability limit ({scene.stability_limit(all_vals):.3g} s for h = "
            f"{scene.grid.cell_size} m) is below k/(g gamma) = {k_max / (scene.g * gamma):.3g} s, which the pressure "
            f"system needs (k = {k_max} m/s): this explicit scheme cannot run so permeable a soil on this grid; "
            "use larger cells or a lower k (a drained, dry layer: water=False)")
    if c <= 0 and scene.water:
        raise ConfigError(
            f"gamma*dt - k/g = {c:.3g} s <= 0 (dt = {dt} s, k = {k_max} m/s): the pressure system "
            f"is not positive definite; use dt > {k_max / (scene.g * gamma):.3g} s"
        )
    if not check_stability:
        return
    dt_crit = critical_dt(scene, params)
    if dt > dt_crit:
        i = int(np.argmin(scene.stability_limits(all_vals)))
        vals = all_vals[i]
        E, nu = type(scene.materials[i]).time_step_stiffness(vals)
        raise ConfigError(
            f"dt = {dt} s is beyond the stability limit of this scheme, about {dt_crit:.3g} s for "
            f"h = {scene.grid.cell_size} m, {scene.points_per_cell}x{scene.points_per_cell} points per cell, "
            f"E = {E:.4g} kPa, nu = {nu:.3g}, rho = {vals['rho']:.3g} Mg/m3; use dt <= "
            f"{stable_dt(scene, params):.3g} s (jmpm.stable_dt, or dt='auto' in the scene)"
        )


def resolve_dtype(dtype):
    """The float type of a run: float64 unless float32 is asked for explicitly."""
    if dtype is None:
        dtype = "float64"
    try:
        d = jnp.dtype(dtype)
    except TypeError:
        raise ConfigError(f"dtype must be 'float64' or 'float32', got {dtype!r}") from None
    if d not in (jnp.dtype(jnp.float64), jnp.dtype(jnp.float32)):
        raise ConfigError(f"dtype must be 'float64' or 'float32', got {dtype!r}")
    if d == jnp.dtype(jnp.float64) and not jax.config.jax_enable_x64:
        raise ConfigError("float64 needs JAX's x64 mode, which `import jmpm` turns on unless JMPM_X64=0 (or it "
                          "was turned off after the import): jax.config.update('jax_enable_x64', True), or pass "
                          "dtype='float32'")
    return d.type


def raise_on_status(status, max_residual=None, integrator="explicit") -> None:
    """Raise `SimulationError` if any failure bit is set.  `status` may be one run's or a batch's
    (any leading axes, e.g. from `jax.vmap`): the message then names the failing members.

    This is how to check a run made under `jax.jit` with `throw=False`: return `result.status`
    from the jitted function and call this on it (inside `jit` the in-graph check can only raise a
    `jax.errors.JaxRuntimeError` that carries the SimulationError's message).  `integrator` (its kind
    or the scene's `jmpm.Explicit` / `jmpm.Implicit`) chooses the causes and fixes named."""
    st = np.asarray(status).astype(np.int64)
    if st.ndim == 0:
        if st:
            try:
                what = "Newton" if status_bits.messages(integrator) is status_bits.IMPLICIT_MESSAGES else "CG"
                extra = "" if max_residual is None else f", max {what} residual {float(max_residual):.3g}"
            except (TypeError, jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
                extra = ""  # traced (a run under jax.grad): the bits say enough
            raise SimulationError(f"simulation failed (status {int(st)}{extra}): " + describe_status(int(st), integrator))
        return
    bad = np.argwhere(st != 0)
    if len(bad):
        members = ", ".join(str(tuple(int(i) for i in b)) if len(b) > 1 else str(int(b[0])) for b in bad[:10])
        more = f" and {len(bad) - 10} more" if len(bad) > 10 else ""
        causes = describe_status(int(np.bitwise_or.reduce(st[st != 0])), integrator)
        raise SimulationError(f"simulation failed in {len(bad)} of {st.size} batch members ({members}{more}): {causes}")


def raise_on_status_callback(status, max_residual, integrator="explicit"):
    """`raise_on_status` with positional arguments (a `jax.debug.callback` target)."""
    raise_on_status(status, max_residual, integrator)


def result_member(result: Result, i: int) -> Result:
    """Member i of a batched `Result` (`simulate_batch`) as the `Result` of a single run."""
    take = lambda a: a[i]  # noqa: E731
    return dataclasses.replace(
        result,
        settlements=take(result.settlements),
        pore_pressure=take(result.pore_pressure),
        boundary=jax.tree_util.tree_map(take, result.boundary),
        fields=jax.tree_util.tree_map(take, result.fields),
        status=take(result.status),
        max_residual=take(result.max_residual),
        final=jax.tree_util.tree_map(take, result.final),
    )


__all__ = ["Result", "SimulationError", "run_model", "make_result", "resolve_dtype", "frame_outputs",
           "with_initial_frame", "checkpoint_plan", "critical_dt", "stable_dt", "validate_run", "describe_status",
           "raise_on_status", "raise_on_status_callback", "first_gauge", "footing_histories", "result_member",
           "simulate_cache_size", "check_step_count", "MAX_STEPS"]
