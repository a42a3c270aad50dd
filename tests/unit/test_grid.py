import jax.numpy as jnp
import numpy as np

from jmpm.kernels.grid import GridSpec, locate


def test_shape_functions_partition_unity_and_reproduce_linear_fields(rng):
    spec = GridSpec(nx=5, ny=3, h=0.5, x0=-1.0, y0=2.0)
    x = np.stack([rng.uniform(-1.0, 1.5, 200), rng.uniform(2.0, 3.5, 200)], axis=1)
    cell, N, dN, outside = locate(spec, jnp.asarray(x))
    assert not bool(jnp.any(outside))
    np.testing.assert_allclose(N.sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(dN.sum(axis=1), 0.0, atol=1e-12)
    nodes = spec.cell_nodes()[np.asarray(cell)]
    xy = spec.node_xy()[nodes]  # (n, 4, 2)
    # sum_I N_I x_I = x and sum_I x_I (x) grad N_I = identity
    np.testing.assert_allclose(np.einsum("pk,pkd->pd", N, xy), x, atol=1e-12)
    np.testing.assert_allclose(np.einsum("pki,pkj->pij", xy, dN), np.broadcast_to(np.eye(2), (200, 2, 2)), atol=1e-12)


def test_cell_lookup_and_outside_flag():
    spec = GridSpec(nx=4, ny=2, h=1.0, x0=0.0, y0=0.0)
    x = jnp.array([[0.5, 0.5], [3.5, 1.5], [4.0, 2.0], [4.1, 1.0], [-0.1, 0.5]])
    cell, _, _, outside = locate(spec, x)
    assert list(np.asarray(cell[:3])) == [0, 7, 7]  # the outer edge belongs to the edge cell
    assert list(np.asarray(outside)) == [False, False, False, True, True]
