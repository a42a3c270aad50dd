"""Staged construction in the time loop: the state of the points of bodies not (or no longer) in place.

The steps weigh each point's mass, weight, stress force and cell volume by its activation weight
(`jmpm.discretisation.activation_weights`, `jmpm.problem.stages`).  After each step the points whose
weight is 0 at its end are set back to what they start from when their body is placed: the
geostatic stress of their placement (`jmpm.integrators.explicit.initial_stress`, from the columns of
`jmpm.discretisation.staged_overburden`), the law's state at it, zero excess pore pressure and
velocity, an undeformed domain (F = I, V = V0).  Their positions follow the grid.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jmpm.discretisation import Model, Params, activation_weights
from jmpm.integrators.explicit import State, initial_law_state, initial_stress, time_after


def reset_inactive(params: Params, model: Model, state: State) -> State:
    """`state` with the points whose activation weight is 0 at its time (`time_after`) set to their
    placement's state (module docstring); `state` itself for a scene without stages."""
    w_p = activation_weights(model, time_after(model, state))
    if w_p is None:
        return state
    out = w_p <= 0

    def pick(start, now):  # per-point arrays: the start where the point is out
        return jnp.where(out.reshape(out.shape + (1,) * (now.ndim - 1)), start, now)

    sigma0 = initial_stress(params, model)
    law0 = initial_law_state(params, model, sigma0)
    dt = state.u_p.dtype
    eye = jnp.broadcast_to(jnp.eye(2, dtype=dt), state.F_p.shape)
    return dataclasses.replace(
        state,
        sigma_p=pick(sigma0, state.sigma_p),
        p_p=pick(jnp.zeros_like(state.p_p), state.p_p),
        v_p=pick(jnp.zeros_like(state.v_p), state.v_p),
        F_p=pick(eye, state.F_p),
        vol_p=pick(model.vol0_p, state.vol_p),
        law=jax.tree_util.tree_map(pick, law0, state.law),
    )


__all__ = ["reset_inactive"]
