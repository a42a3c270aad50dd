"""The particle-grid transfers the solver's step uses (jmpm.transfer), against invariants and
analytic fields."""

import jax.numpy as jnp
import numpy as np

from jmpm.grid import GridSpec, locate
from jmpm.transfer import (
    gather_values_and_gradients,
    mass_and_momentum_to_nodes,
    scatter_to_nodes,
    stress_force_rows,
)


def _particles(rng, spec, n=300):
    x = np.stack([rng.uniform(spec.x0, spec.x0 + spec.nx * spec.h, n),
                  rng.uniform(spec.y0, spec.y0 + spec.ny * spec.h, n)], 1)
    cell, N, dN, _ = locate(spec, jnp.asarray(x))
    return jnp.asarray(spec.cell_nodes())[cell], N, dN, x


def test_particle_to_grid_conserves_mass_and_momentum(rng):
    spec = GridSpec(nx=6, ny=4, h=0.25, x0=0.0, y0=0.0)
    nodes, N, dN, _ = _particles(rng, spec)
    mass = jnp.asarray(rng.uniform(0.1, 2.0, N.shape[0]))
    v = jnp.asarray(rng.normal(size=(N.shape[0], 2)))
    m_I, mv_I = mass_and_momentum_to_nodes(spec.n_nodes, nodes, N, mass, v)
    np.testing.assert_allclose(m_I.sum(), mass.sum(), rtol=1e-13)
    np.testing.assert_allclose(mv_I.sum(axis=0), (mass[:, None] * v).sum(axis=0), rtol=1e-12)
    assert np.all(np.asarray(m_I) >= 0)


def test_gather_is_exact_for_a_bilinear_field_and_its_gradient(rng):
    spec = GridSpec(nx=5, ny=3, h=0.5, x0=-1.0, y0=2.0)
    nodes, N, dN, x = _particles(rng, spec)
    xy = spec.node_xy()
    # a field the Q4 basis holds exactly: linear in x and y plus the bilinear xy term
    q_I = jnp.asarray(np.stack([1.0 + 2.0 * xy[:, 0] - 3.0 * xy[:, 1], 0.5 * xy[:, 0] * xy[:, 1]], axis=1))
    vals, grads = gather_values_and_gradients(nodes, N, dN, q_I)
    exact = np.stack([1.0 + 2.0 * x[:, 0] - 3.0 * x[:, 1], 0.5 * x[:, 0] * x[:, 1]], axis=1)
    np.testing.assert_allclose(vals, exact, atol=1e-12)
    np.testing.assert_allclose(grads[:, 0], np.broadcast_to([2.0, -3.0], (len(x), 2)), atol=1e-12)
    np.testing.assert_allclose(grads[:, 1], np.stack([0.5 * x[:, 1], 0.5 * x[:, 0]], axis=1), atol=1e-12)


def test_a_constant_stress_is_self_equilibrated_and_its_boundary_forces_are_the_traction(rng):
    spec = GridSpec(nx=6, ny=4, h=0.25, x0=0.0, y0=0.0)
    nodes, N, dN, _ = _particles(rng, spec)
    vol = jnp.asarray(rng.uniform(0.001, 0.01, N.shape[0]))
    sigma = jnp.broadcast_to(jnp.array([1.0, -2.0, 0.5, 0.3]), (N.shape[0], 4))  # (xx, yy, xy, zz)
    f = scatter_to_nodes(spec.n_nodes, nodes, stress_force_rows(vol, sigma, dN))
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12)  # internal forces sum to zero
    # one particle filling one cell exactly (the centre, V = h^2): -V sigma . grad N at the four corners
    h = spec.h
    c, N1, dN1, _ = locate(spec, jnp.array([[0.5 * h, 0.5 * h]]))
    rows = np.asarray(stress_force_rows(jnp.array([h * h]), sigma[:1], dN1))[0]
    s = np.array([[1.0, 0.5], [0.5, -2.0]])
    expected = -h * h * np.einsum("ij,kj->ki", s, np.asarray(dN1[0]))
    np.testing.assert_allclose(rows, expected, atol=1e-14)
