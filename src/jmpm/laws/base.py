"""Constitutive laws of the soil skeleton, behind one interface.

A law is a static value (hashable, no array fields: part of the compiled program's key) with

* ``param_names``: the `jmpm.Params` fields it reads (their values are traced leaves, so changing
  them never recompiles and `jax.grad` reaches them);
* ``init_state(params, n_p, dtype)``: its per-particle state (a dict of arrays with leading axis
  n_p, e.g. plastic strain and hardening variables; ``{}`` for a law without memory), carried in
  `State.law` and in checkpoints;
* ``state_variables``: the declaration of that state (`jmpm.laws.registry.StateVariable`: name,
  unit, shape per particle, and whether it is saved with the fields of a run, `saved_fields`);
* ``update(params, state, sigma, grad_du, dt) -> (state, sigma)``: one particle over one step, a
  pure function: effective stress ``sigma`` (4,) = (xx, yy, xy, zz) [kPa], tension positive,
  the increment ``grad_du`` of the displacement gradient d(du_i)/dx_j [-] and the step dt [s].
  ``grad_du`` is (2, 2) in plane strain (the out-of-plane strain is zero) and (3, 3) in
  axisymmetry (`jmpm.Scene` ``geometry="axisymmetric"``): the in-plane block (x = r, y = z) and
  the hoop strain increment du_r / r at [2, 2], the other entries zero; ``zz`` of the stress is
  then the hoop stress (`jmpm.laws.kinematics.hoop_strain`, `in_plane`).  The step vmaps it over
  the particles.  The objective (Jaumann) rotation of the stress is kinematics and is added by the
  step, not by the law, so a law states its rate law only;
* ``geometries``: the geometries the law handles, ``("plane_strain", "axisymmetric")`` for one
  that reads the hoop strain (every built-in law).  A law without the attribute is taken as plane
  strain only (`geometries_of`) and an axisymmetric scene refuses it: a law written for the
  (2, 2) gradient runs unchanged in plane strain; to run in axisymmetry it adds the hoop strain
  ``grad_du[2, 2]`` where its (3, 3) form has one (to its trace and its ``zz`` component) and
  declares both geometries.

Optionally ``at_rest(params, state, sigma) -> state``: one particle's state given its initial
(geostatic) stress (Cam-Clay's preconsolidation pressure from the OCR); and ``k0(params)``: the
ratio sigma'_h / sigma'_v of the geostatic start (default nu / (1 - nu), the elastic one).  A
scene whose materials have different laws (layers) runs them all through `MixedLaw`; per-particle
parameter values reach ``update`` already taken for the particle's material (the step vmaps them
with the particles).

The consistent tangent an implicit solver needs is `tangent` (forward-mode AD of ``update``), not
a second hand-written formula.  A material value (`jmpm.Material`) names its law with its ``law``
property.  A law and its material (parameters, their checks, the time step's stiffness) live in
one file, registered with `jmpm.laws.registry.register`; the built-in ones are
`jmpm.laws.linear_elastic`, `jmpm.laws.mohr_coulomb` and `jmpm.laws.cam_clay`, and a law in the
user's own code plugs in the same way (the interface is all the solver sees).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jmpm.kernels.types import ParticleGradient, ParticleStress
from jmpm.laws.linear_elastic import LinearElastic  # re-exported: the default law


def geometries_of(law) -> tuple[str, ...]:
    """The geometries ``law`` declares (its ``geometries``; plane strain only without one)."""
    return tuple(getattr(law, "geometries", ("plane_strain",)))


def at_rest_ratio(law, params):
    """K0 = sigma'_h / sigma'_v of the geostatic start: ``law.k0(params)``, else nu / (1 - nu)."""
    k0 = getattr(law, "k0", None)
    return k0(params) if k0 is not None else params.nu / (1 - params.nu)


@dataclass(frozen=True)
class MixedLaw:
    """The laws of a layered scene whose materials differ in law (an elastic fill on a Mohr-Coulomb
    clay): every particle is advanced by its own material's law.

    ``laws``: the distinct laws; ``of_material``: the index in ``laws`` of each material's law.
    The state is the union of the laws' state dicts (a key two laws share, ``plastic_strain``,
    is one array) plus ``"_law"``, the int32 index of each particle's law.  Each law is evaluated
    for every particle and the particle's own result kept (the cost is the sum of the laws'); the
    other laws see the particle's parameters completed with finite stand-ins (`Params.resolve`),
    so nothing non-finite reaches the gradient."""

    laws: tuple
    of_material: tuple

    @property
    def param_names(self) -> tuple:
        names = []
        for law in self.laws:
            names += [n for n in law.param_names if n not in names]
        return tuple(names)

    @property
    def geometries(self) -> tuple:
        """The geometries every one of the laws declares (`geometries_of`)."""
        return tuple(g for g in geometries_of(self.laws[0]) if all(g in geometries_of(law) for law in self.laws))

    @property
    def state_variables(self) -> tuple:
        """The laws' declared state variables, a name two laws share once."""
        out = {}
        for law in self.laws:
            for v in getattr(law, "state_variables", ()):
                out.setdefault(v.name, v)
        return tuple(out.values())

    def init_state(self, params, n_p: int, dtype, material_p=None) -> dict:
        state = {}
        for law in self.laws:
            sub = law.init_state(params, n_p, dtype)
            if not isinstance(sub, dict):
                raise TypeError(f"{type(law).__name__}.init_state must return a dict to be mixed with other laws")
            state.update({k: v for k, v in sub.items() if k not in state})
        which = jnp.zeros((n_p,), jnp.int32) if material_p is None else jnp.asarray(self.of_material, jnp.int32)[material_p]
        return {**state, "_law": which}

    def k0(self, params):
        raise NotImplementedError("MixedLaw has no single K0: take each material's law's (at_rest_ratio)")

    def at_rest(self, params, state, sigma):
        """Each law's `at_rest` (where it has one) for the particles of that law."""
        new = dict(state)
        for i, law in enumerate(self.laws):
            if hasattr(law, "at_rest"):
                s_i = law.at_rest(params, state, sigma)
                new.update({k: jnp.where(state["_law"] == i, v, new[k]) for k, v in s_i.items() if k != "_law"})
        return new

    def update(self, params, state, sigma, grad_du, dt):
        which = state["_law"]
        new, sigma_new = dict(state), sigma
        for i, law in enumerate(self.laws):
            s_i, sig_i = law.update(params, state, sigma, grad_du, dt)
            mine = which == i
            sigma_new = jnp.where(mine, sig_i, sigma_new)
            new.update({k: jnp.where(mine, v, new[k]) for k, v in s_i.items()})
        return new, sigma_new


def law_of(materials) -> object:
    """The law a scene with these materials runs: the common one, else a `MixedLaw`."""
    laws = []
    for m in materials:
        if m.law not in laws:
            laws.append(m.law)
    if len(laws) == 1:
        return laws[0]
    return MixedLaw(laws=tuple(laws), of_material=tuple(laws.index(m.law) for m in materials))


def saved_fields(law) -> tuple[str, ...]:
    """The names of the state variables of `law` that a run saves with its fields (those declared
    ``saved`` in its ``state_variables``; a law without the declaration saves none)."""
    return tuple(v.name for v in getattr(law, "state_variables", ()) if v.saved)


def tangent(law, params, state, sigma, grad_du, dt):
    """d sigma_new / d grad_du of one particle, (4, 2, 2) (axisymmetric: (4, 3, 3)), by forward-mode
    AD of ``law.update``."""
    return jax.jacfwd(lambda g: law.update(params, state, sigma, g, dt)[1])(grad_du)


def update_particles(law, params, state, sigma_p: ParticleStress, grad_du_p: ParticleGradient,
                     dt: float, per_particle: bool = False) -> tuple[object, ParticleStress]:
    """``law.update`` over all particles: state (leading axis n_p), sigma (n_p, 4), grad (n_p, 2, 2)
    (axisymmetric: (n_p, 3, 3));
    ``params`` the same for all, or with `per_particle` each field (n_p,) (layers)."""
    return jax.vmap(law.update, (particle_axes(params, per_particle), 0, 0, 0, None))(params, state, sigma_p,
                                                                                     grad_du_p, dt)


def particle_axes(params, per_particle: bool):
    """vmap axes of per-particle parameter values: every (n_p,) field mapped, the scalars (the fluid's
    Kf, rho_w) shared; None (all shared) for one material."""
    return jax.tree_util.tree_map(lambda v: 0 if jnp.ndim(v) else None, params) if per_particle else None


__all__ = ["LinearElastic", "MixedLaw", "at_rest_ratio", "geometries_of", "law_of", "saved_fields", "tangent", "update_particles"]
