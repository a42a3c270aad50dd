"""The initial state of ground that is not horizontal: gravity loading with local damping.

The K0 start (`jmpm.integrators.explicit.geostatic_stress`) is in equilibrium for horizontal layers only; a slope,
an embankment or a levee starting from it moves as soon as the run begins.  `settle_under_gravity`
runs the scene's own discretisation under gravity alone (no loads, footings held still; the
contributions of `Scene.boundary` act and keep the state they reach, e.g. a spring base's
compression under the weight), drained
(the excess pore pressure stays 0: the buoyant weight below the water table, the full weight above
it) and with local damping, from the K0 state until it is at rest, and returns that state with the
displacements, velocities and step count set back to zero: the stresses (and any plastic state the
gravity loading caused) are kept.  Pass it to `jmpm.simulate(..., initial=state)`.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from jmpm.discretisation import Params, discretize
from jmpm.integrators.step import initial_state
from jmpm.integrators.table import Explicit
from jmpm.problem.scene import ConfigError, Scene, as_polygon
from jmpm.run.engine import resolve_dtype, run_model, validate_run


def settle_under_gravity(params: Params, scene: Scene, *, t: float | None = None, damping: float = 0.7, dtype=None):
    """The state at rest under gravity of `scene` (see the module docstring).

    Args:
        params: the material values (as for `jmpm.simulate`; may be traced).
        scene: a scene with gravity.
        t: duration of the damped phase [s]; default 40 transit times of the slowest elastic wave over
            the height of the bodies.
        damping: the local damping of the phase (`Explicit.damping`).
        dtype: as for `jmpm.simulate`.

    Returns:
        A `jmpm.integrators.explicit.State` for `jmpm.simulate(params, scene, initial=state)`; its ``max_residual``
        holds the largest nodal speed at the end of the phase [m/s] (a measure of how still it is).

    Raises:
        ConfigError: a scene without gravity, or values `jmpm.simulate` would refuse.
    """
    if not scene.gravity:
        raise ConfigError("settle_under_gravity needs a scene with gravity=True")
    validate_run(params, scene)
    # drained: no pressure solve holds the volumetric modes, so the dry skeleton's limit applies
    explicit = _settling_integrator(scene.integrator, damping)
    dt = min(scene.time_step, explicit.safety * scene.replace(water=False).stability_limit())
    if t is None:
        ys = [y for b in scene.bodies for y in np.asarray(as_polygon(b).vertices)[:, 1]]
        height = max(ys) - min(ys)
        c_min = min(math.sqrt(m.constrained_modulus / m.rho) for m in scene.materials)
        t = 40.0 * height / c_min
    n = max(1, math.ceil(t / dt))
    phase = scene.replace(loads=(), footings=(), gauges=(), sensors=(), dt=dt, t_end=n * dt, output_interval=n * dt,
                          initial_state="k0",
                          integrator=explicit,
                          output=dataclasses.replace(scene.output, save_fields=False))
    model = dataclasses.replace(discretize(phase, resolve_dtype(dtype)), drained_phase=True, unroll=1)
    p = params.resolve(scene, model.x0_p.dtype)
    final = run_model(p, model, initial_state(p, model))[0]
    speed = jnp.max(jnp.abs(final.v_p))
    full = discretize(scene, resolve_dtype(dtype))
    start = initial_state(p, full)  # the shapes of the full scene (footings, tracers)
    boundary = {**start.boundary, **{c.name: final.boundary[c.name] for c in scene.boundary}}
    return dataclasses.replace(
        start, sigma_p=final.sigma_p, law=final.law, boundary=boundary, status=final.status, max_residual=speed)


def _settling_integrator(integrator, damping: float) -> Explicit:
    """The explicit integrator of the damped phase: the scene's own with `damping`, or for an
    implicit scene an `Explicit` with its Newmark constants and FLIP fraction."""
    if integrator.implicit:
        return Explicit(beta=integrator.beta, gamma=integrator.gamma, flip=integrator.flip, damping=damping)
    return dataclasses.replace(integrator, damping=damping)


__all__ = ["settle_under_gravity"]
