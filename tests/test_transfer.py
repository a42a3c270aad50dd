import jax.numpy as jnp
import numpy as np

from jmpm.grid import GridSpec, locate
from jmpm.transfer import gather_from_nodes, lumped_mass_and_momentum, internal_force


def _particles(rng, spec, n=300):
    x = np.stack([rng.uniform(spec.x0, spec.x0 + spec.nx * spec.h, n), rng.uniform(spec.y0, spec.y0 + spec.ny * spec.h, n)], 1)
    cell, N, dN, _ = locate(spec, jnp.asarray(x))
    return jnp.asarray(spec.cell_nodes())[cell], N, dN


def test_particle_to_grid_conserves_mass_and_momentum(rng):
    spec = GridSpec(nx=6, ny=4, h=0.25, x0=0.0, y0=0.0)
    nodes, N, dN = _particles(rng, spec)
    mass = jnp.asarray(rng.uniform(0.1, 2.0, N.shape[0]))
    v = jnp.asarray(rng.normal(size=(N.shape[0], 2)))
    m_I, mv_I = lumped_mass_and_momentum(spec.n_nodes, nodes, N, mass, v)
    np.testing.assert_allclose(m_I.sum(), mass.sum(), rtol=1e-13)
    np.testing.assert_allclose(mv_I.sum(axis=0), (mass[:, None] * v).sum(axis=0), rtol=1e-12)


def test_uniform_velocity_round_trip_and_constant_stress_is_self_equilibrated(rng):
    spec = GridSpec(nx=6, ny=4, h=0.25, x0=0.0, y0=0.0)
    nodes, N, dN = _particles(rng, spec)
    v_I = jnp.broadcast_to(jnp.array([0.3, -1.2]), (spec.n_nodes, 2))
    np.testing.assert_allclose(gather_from_nodes(nodes, N, v_I), np.broadcast_to([0.3, -1.2], (N.shape[0], 2)), atol=1e-13)
    vol = jnp.asarray(rng.uniform(0.001, 0.01, N.shape[0]))
    sigma = jnp.broadcast_to(jnp.array([[1.0, 0.5], [0.5, -2.0]]), (N.shape[0], 2, 2))
    f = internal_force(spec.n_nodes, nodes, dN, vol, sigma)
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12)  # internal forces sum to zero
