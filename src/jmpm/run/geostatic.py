"""The initial state of ground that is not horizontal: gravity loading to rest.

The K0 start (`jmpm.integrators.explicit.geostatic_stress`) is in equilibrium for horizontal layers only; a slope,
an embankment or a levee starting from it moves as soon as the run begins.  `settle_under_gravity`
runs the scene's own discretisation under gravity alone (no loads, footings held still; the
contributions of `Scene.boundary` act in their form at rest, `Boundary.at_rest`, and keep the state
they reach, e.g. a spring base's compression under the weight or a rigid body's reaction, held where
it is at t = 0), drained (the excess pore pressure stays 0: the buoyant weight below
the water table, the full weight above it), from the K0 state until it is in equilibrium, and
returns that state with the displacements, velocities and step count set back to zero: the
stresses (and any plastic state the gravity loading caused) are kept.  Pass it to
`jmpm.simulate(..., initial=state)`; ``Scene(initial_state="settled")`` does this by itself.

Two routes reach the equilibrium, by default the scene's own integrator's:

* ``"damped"`` (explicit scenes): explicit steps with local damping until the body is at rest
  (40 transit times of the slowest elastic wave by default);
* ``"implicit"`` (implicit scenes): a few quasi-static implicit steps, drained, under the full
  weight, as the K0 procedure of FE codes is followed by a step that balances the K0 stress
  against the weight: the first Newton solve reaches the equilibrium (exactly, for a small-strain
  elastic body), the next ones follow the geometry it changed.  Elastic bodies reach the same state
  by both routes; a plastic one may differ by its path (damped dynamics against a static solve).
"""
from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from jmpm.discretisation import Params, discretize
from jmpm.integrators.step import initial_state
from jmpm.integrators.table import Explicit, Implicit
from jmpm.problem.checks import integer_in, require
from jmpm.problem.options import Uniform
from jmpm.problem.scene import ConfigError, Scene, as_polygon
from jmpm.run.engine import resolve_dtype, run_model, validate_run


def settle_under_gravity(params: Params, scene: Scene, *, t: float | None = None, damping: float = 0.7, dtype=None,
                         method: str = "auto", steps: int = 4):
    """The state in equilibrium under gravity of `scene` (see the module docstring).

    Args:
        params: the material values (as for `jmpm.simulate`; may be traced).
        scene: a scene with gravity.
        t: ``"damped"``: duration of the damped phase [s]; default 40 transit times of the slowest
            elastic wave over the height of the bodies.
        damping: ``"damped"``: the local damping of the phase (`Explicit.damping`).
        dtype: as for `jmpm.simulate`.
        method: ``"damped"``, ``"implicit"`` or ``"auto"`` (the default: ``"implicit"`` for a scene with
            `jmpm.Implicit`, ``"damped"`` for one with `jmpm.Explicit`).
        steps: ``"implicit"``: the number of equal parts the out-of-balance force is applied in (>= 1).

    Returns:
        A `jmpm.integrators.explicit.State` for `jmpm.simulate(params, scene, initial=state)`; its
        ``max_residual`` holds, for ``"damped"``, the largest nodal speed at the end of the phase
        [m/s] (a measure of how still it is), for ``"implicit"`` the last step's Newton residual.

    Raises:
        ConfigError: a scene without gravity, an unknown method, or values `jmpm.simulate` would refuse.
    """
    if not scene.gravity:
        raise ConfigError("settle_under_gravity needs a scene with gravity=True")
    require(method in ("auto", "damped", "implicit"),
            f"settle_under_gravity: method must be 'auto', 'damped' or 'implicit', got {method!r}")
    validate_run(params, scene)
    if method == "implicit" or (method == "auto" and scene.integrator.implicit):
        phase = _implicit_phase(scene, integer_in("settle_under_gravity steps", steps, 1, 10_000))
    else:
        phase = _damped_phase(scene, t, damping)
    model = dataclasses.replace(discretize(phase, resolve_dtype(dtype)), drained_phase=True, unroll=1)
    p = params.resolve(scene, model.x0_p.dtype)
    final = run_model(p, model, initial_state(p, model))[0]
    rest = final.max_residual if phase.integrator.implicit else jnp.max(jnp.abs(final.v_p))
    full = discretize(scene, resolve_dtype(dtype))
    start = initial_state(p, full)  # the shapes of the full scene (footings, tracers)
    boundary = {**start.boundary, **{c.name: final.boundary[c.name] for c in scene.boundary}}
    return dataclasses.replace(
        start, sigma_p=final.sigma_p, law=final.law, boundary=boundary, status=final.status, max_residual=rest)


def _phase(scene: Scene, integrator, dt: float, n: int) -> Scene:
    """The settling phase of `scene`: gravity alone, n steps of dt, no outputs but its end."""
    return scene.replace(loads=(), footings=(), gauges=(), sensors=(), dt=dt, t_end=n * dt, output_interval=n * dt,
                         initial_state="k0", integrator=integrator, boundary=tuple(c.at_rest() for c in scene.boundary),
                         output=dataclasses.replace(scene.output, save_fields=False))


def _damped_phase(scene: Scene, t: float | None, damping: float) -> Scene:
    """Explicit steps with local damping for `t` [s] (default 40 wave transits over the bodies' height)."""
    # drained: no pressure solve holds the volumetric modes, so the dry skeleton's limit applies
    explicit = _settling_integrator(scene.integrator, damping)
    # the limit of the phase's own (explicit) integrator: an implicit scene's own limit is infinite
    limit = scene.replace(water=False, integrator=explicit).stability_limit()
    dt = explicit.safety * limit if scene.integrator.implicit else min(scene.time_step, explicit.safety * limit)
    if t is None:
        ys = [y for b in scene.bodies for y in np.asarray(as_polygon(b).vertices)[:, 1]]
        height = max(ys) - min(ys)
        c_min = min(math.sqrt(m.constrained_modulus / m.rho) for m in scene.materials)
        t = 40.0 * height / c_min
    n = max(1, math.ceil(t / dt))
    return _phase(scene, explicit, dt, n)


def _implicit_phase(scene: Scene, steps: int) -> Scene:
    """`steps` quasi-static implicit steps (1 s each: drained and rate-free, time has no scale here)
    of the scene's own Newton solver under the full weight: the first brings the K0 state to
    equilibrium, the others follow the change of geometry it caused (large strain) and let a
    plastic state settle."""
    base = scene.integrator if scene.integrator.implicit else Implicit()
    implicit = dataclasses.replace(base, dynamics="quasi_static", steps=Uniform())
    return _phase(scene, implicit, 1.0, steps)


def _settling_integrator(integrator, damping: float) -> Explicit:
    """The explicit integrator of the damped phase: the scene's own with `damping`, or for an
    implicit scene an `Explicit` with its Newmark constants and FLIP fraction."""
    if integrator.implicit:
        return Explicit(beta=integrator.beta, gamma=integrator.gamma, flip=integrator.flip, damping=damping)
    return dataclasses.replace(integrator, damping=damping)


__all__ = ["settle_under_gravity"]
