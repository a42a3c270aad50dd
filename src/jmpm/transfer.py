"""Particle <-> grid transfers with the Q4 shape functions (the paper's eq. 10).

Every particle talks to the four nodes of the cell that contains it: ``nodes_p`` is (n_p, 4),
``N_p`` (n_p, 4) and ``dN_p`` (n_p, 4, 2) come from `jmpm.grid.locate`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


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


def gather_from_nodes(nodes_p: jnp.ndarray, N_p: jnp.ndarray, q_I: jnp.ndarray) -> jnp.ndarray:
    """Interpolate a nodal field to particles: sum_I N_I(x_p) q_I.  q_I: (n_nodes, d) -> (n_p, d)."""
    return jnp.einsum("pk,pkd->pd", N_p, q_I[nodes_p])


def gather_gradient(nodes_p: jnp.ndarray, dN_p: jnp.ndarray, q_I: jnp.ndarray) -> jnp.ndarray:
    """Gradient of a nodal vector field at particles: (grad q)_ij = sum_I q_Ii dN_I/dx_j -> (n_p, 2, 2)."""
    return jnp.einsum("pki,pkj->pij", q_I[nodes_p], dN_p)


def lumped_mass_and_momentum(n_nodes, nodes_p, N_p, mass_p, v_p):
    """Lumped nodal mass m_I = sum_p M_p N_I(x_p) [Mg] and momentum sum_p M_p v_p N_I [Mg m/s]."""
    m_I = scatter_to_nodes(n_nodes, nodes_p, mass_p[:, None] * N_p)
    mv_I = scatter_to_nodes(n_nodes, nodes_p, (mass_p[:, None] * N_p)[:, :, None] * v_p[:, None, :])
    return m_I, mv_I


def internal_force(n_nodes, nodes_p, dN_p, vol_p, sigma_p):
    """f_I = -sum_p V_p sigma_p . grad N_I(x_p) [kN/m] for a symmetric 2x2 stress sigma_p (n_p, 2, 2)."""
    w = -vol_p[:, None, None] * jnp.einsum("pij,pkj->pki", sigma_p, dN_p)
    return scatter_to_nodes(n_nodes, nodes_p, w)
