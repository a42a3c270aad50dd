"""A model's step and its state at the start, for either integrator: the explicit Newmark step with
implicit pressure (`jmpm.integrators.explicit`) or the implicit Newton step
(`jmpm.integrators.implicit`), chosen by the model's integrator (`jmpm.Explicit`, `jmpm.Implicit`)."""

from __future__ import annotations

from jmpm.discretisation import Model, Params
from jmpm.integrators.activation import reset_inactive
from jmpm.integrators.explicit import State, explicit_step, rest_state
from jmpm.integrators.implicit import implicit_step, initial_newton


def initial_state(params: Params, model: Model) -> State:
    """At rest, zero excess pressure; with gravity the geostatic effective stress
    (`jmpm.integrators.explicit.geostatic_stress`); for the implicit integrator, no Newton matrix
    yet (`jmpm.integrators.implicit.initial_newton`)."""
    implicit = model.integrator.implicit
    return rest_state(params, model, initial_newton(model, model.x0_p.dtype) if implicit else {})


def step(params: Params, model: Model, state: State) -> State:
    """Advance one step of `model.dt` (or of the graded schedule) with the model's integrator; with
    staged construction, the points of bodies not in place at its end back to their placement's state
    (`jmpm.integrators.activation.reset_inactive`)."""
    if model.integrator.implicit:
        new = implicit_step(model.integrator, params, model, state)
    else:
        new = explicit_step(model.integrator, params, model, state)
    return new if model.activation is None else reset_inactive(params, model, new)


__all__ = ["initial_state", "step"]
