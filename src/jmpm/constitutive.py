"""Constitutive laws of the soil skeleton, behind one interface.

A law is a static value (hashable, no array fields: part of the compiled program's key) with

* ``param_names``: the `jmpm.Params` fields it reads (their values are traced leaves, so changing
  them never recompiles and `jax.grad` reaches them);
* ``init_state(params, n_p, dtype)``: its per-particle state (a pytree of arrays with leading axis
  n_p, e.g. plastic strain and hardening variables; ``{}`` for a law without memory), carried in
  `State.law` and in checkpoints;
* ``update(params, state, sigma, grad_du, dt) -> (state, sigma)``: one particle over one step, a
  pure function: effective stress ``sigma`` (4,) = (xx, yy, xy, zz) [kPa], tension positive,
  the increment ``grad_du`` (2, 2) of the displacement gradient d(du_i)/dx_j [-] and the step dt
  [s].  The step vmaps it over the particles.  The objective (Jaumann) rotation of the stress is
  kinematics and is added by the step, not by the law, so a law states its rate law only.

The consistent tangent an implicit solver needs is `tangent` (forward-mode AD of ``update``), not
a second hand-written formula.  A material value (`jmpm.Material`) names its law with its ``law``
property; a new law is a new class here (or in the user's own code: the interface is all the
solver sees).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax

from . import material as elastic
from ._types import ParticleGradient, ParticleStress


@dataclass(frozen=True)
class LinearElastic:
    """Plane-strain linear elasticity in rate form: d sigma = lambda tr(d eps) I + 2 mu d eps, with
    d eps the symmetric part of ``grad_du`` (the step adds the Jaumann rotation).  Parameters E
    [kPa] and nu [-]; no internal state.

    At finite strain this is the Jaumann rate of the Cauchy effective stress linear in the rate of
    deformation; the step passes the increment's gradient on the mid-step configuration, so in
    one-dimensional (oedometric) compression it integrates to sigma'_zz = M ln(stretch), M the
    constrained modulus (the law of `jmpm.analytic.LargeStrainConsolidation`)."""

    param_names = ("E", "nu")

    def init_state(self, params, n_p: int, dtype) -> dict:
        return {}

    def update(self, params, state, sigma, grad_du, dt):
        return state, sigma + elastic.elastic_increment(params.E, params.nu, grad_du)


def tangent(law, params, state, sigma, grad_du, dt):
    """d sigma_new / d grad_du of one particle, (4, 2, 2), by forward-mode AD of ``law.update``."""
    return jax.jacfwd(lambda g: law.update(params, state, sigma, g, dt)[1])(grad_du)


def update_particles(law, params, state, sigma_p: ParticleStress, grad_du_p: ParticleGradient,
                     dt: float) -> tuple[object, ParticleStress]:
    """``law.update`` over all particles: state (leading axis n_p), sigma (n_p, 4), grad (n_p, 2, 2)."""
    return jax.vmap(law.update, (None, 0, 0, 0, None))(params, state, sigma_p, grad_du_p, dt)


__all__ = ["LinearElastic", "tangent", "update_particles"]
