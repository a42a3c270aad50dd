"""Particle <-> grid transfers with the Q4 shape functions (the paper's eq. 10).

Every particle talks to K nodes (the four of its cell with linear shape functions, those of the
cells its domain overlaps with GIMP, `jmpm.shape`): ``nodes_p`` is (n_p, K), ``N_p`` (n_p, K) and
``dN_p`` (n_p, K, 2).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._types import NodeScalar, NodeVector, ParticleNodeGradients, ParticleNodes, ParticleScalar, ParticleStress, ParticleVector


def scatter_to_nodes(n_nodes: int, nodes_p: jnp.ndarray, w_p: jnp.ndarray) -> jnp.ndarray:
    """Sum per-(particle, node) contributions onto the nodes.

    Args:
        n_nodes: number of grid nodes.
        nodes_p: (n_p, 4) node indices.
        w_p: (n_p, 4) or (n_p, 4, d) contributions.

    Returns:
        (n_nodes,) or (n_nodes, d) nodal sums.
    """
    flat = w_p.reshape((nodes_p.size,) + w_p.shape[2:])
    return jax.ops.segment_sum(flat, nodes_p.reshape(-1), num_segments=n_nodes)


def _take(q_I, nodes_p):
    """q_I[nodes_p] for indices known to be in range (no wrapping of negative indices per element).
    The caller passes q_I through `jmpm._fusion.materialise` where it is computed from other fields,
    so the gather reads it rather than recomputing it per gathered element."""
    return q_I.at[nodes_p].get(mode="promise_in_bounds")


def gather_from_nodes(nodes_p: jnp.ndarray, N_p: jnp.ndarray, q_I: jnp.ndarray) -> jnp.ndarray:
    """Interpolate a nodal field to particles: sum_I N_I(x_p) q_I.  q_I: (n_nodes, d) -> (n_p, d)."""
    q = _take(q_I, nodes_p)
    return sum(N_p[:, k, None] * q[:, k] for k in range(q.shape[1]))


def gather_gradient(nodes_p: jnp.ndarray, dN_p: jnp.ndarray, q_I: jnp.ndarray) -> jnp.ndarray:
    """Gradient of a nodal vector field at particles: (grad q)_ij = sum_I q_Ii dN_I/dx_j -> (n_p, 2, 2)."""
    q = _take(q_I, nodes_p)
    return sum(q[:, k, :, None] * dN_p[:, k, None, :] for k in range(q.shape[1]))


def mass_and_momentum_to_nodes(n_nodes: int, nodes_p: ParticleNodes, N_p: ParticleNodes, mass_p: ParticleScalar,
                               v_p: ParticleVector, share_p=None) -> tuple[NodeScalar, NodeVector] | tuple:
    """Lumped nodal mass m_I = sum_p M_p N_I(x_p) [Mg] and momentum sum_p M_p N_I(x_p) v_p
    [Mg m/s], in one fused scatter: (n_nodes,), (n_nodes, 2).

    With ``share_p`` (n_p, K) (`jmpm.shape.Support.share`), also the nodal mass floor
    sum_p M_p share_Ip [Mg]: a node's mass if the material in each cell it touches were spread
    evenly over the cell (`jmpm.step`)."""
    mN = mass_p[:, None] * N_p  # (n_p, K)
    cols = [mN[:, :, None], mN[:, :, None] * v_p[:, None, :]]
    if share_p is not None:
        cols.append((mass_p[:, None] * share_p)[:, :, None])
    nodal = scatter_to_nodes(n_nodes, nodes_p, jnp.concatenate(cols, axis=2))
    if share_p is None:
        return nodal[:, 0], nodal[:, 1:]
    return nodal[:, 0], nodal[:, 1:3], nodal[:, 3]


def stress_force_rows(vol_p: ParticleScalar, sigma_p: ParticleStress, dN_p: ParticleNodeGradients):
    """Per-(particle, node) internal force rows -V_p sigma_p . grad N_I(x_p) [kN/m], (n_p, K, 2), for
    stored stresses (n_p, 4) = (xx, yy, xy, zz); `scatter_to_nodes` sums them (together with load
    rows, in one scatter)."""

    sxx, syy, sxy = sigma_p[:, 0, None], sigma_p[:, 1, None], sigma_p[:, 2, None]
    dx, dy = dN_p[..., 0], dN_p[..., 1]
    return -vol_p[:, None, None] * jnp.stack([sxx * dx + sxy * dy, sxy * dx + syy * dy], axis=2)


def gather_values_and_gradients(nodes_p: ParticleNodes, N_p: ParticleNodes, dN_p: ParticleNodeGradients, q_I):
    """Values and gradients at the particles of a stacked nodal field q_I (n_nodes, d), one gather:
    (n_p, d) interpolated values and (n_p, d, 2) gradients d q_i / d x_j."""
    q = _take(q_I, nodes_p)  # (n_p, 4, d)
    # explicit sums over the four nodes: elementwise, so XLA fuses them into one loop
    vals = sum(N_p[:, k, None] * q[:, k] for k in range(q.shape[1]))
    grads = sum(q[:, k, :, None] * dN_p[:, k, None, :] for k in range(q.shape[1]))
    return vals, grads
