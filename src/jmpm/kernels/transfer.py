"""Particle <-> grid transfers with the Q4 shape functions (the paper's eq. 10).

Every particle talks to K nodes (the four of its cell with linear shape functions, the 3 x 3 around
it with GIMP, whose domain overlaps the neighbouring cells: `jmpm.kernels.shape`).

Two forms of the same sums:
* windowed (what the steps use: `mass_and_momentum`, `internal_force`, `spread`, `interpolate`,
  `interpolate_gradient`, `interpolate_with_gradient`, `pieces_to_cells`, `cells_at_pieces`): a
  point's n x n nodes are one window of one scatter or gather at its anchor node, its weights the
  per-axis factors of `jmpm.kernels.shape.Support`, the contractions reductions over the window (their
  transposes in reverse mode are broadcasts and one windowed gather or scatter);
* flat (per-(point, node) rows with explicit node indices: ``nodes_p`` (n_p, K), ``N_p`` (n_p, K),
  ``dN_p`` (n_p, K, 2)): `scatter_to_nodes`, `gather_from_nodes` (the tracers, 4 nodes each), and
  `gather_gradient`, `gather_values_and_gradients`, `mass_and_momentum_to_nodes`, `stress_force_rows`,
  kept as the reference the windowed form is tested against (`tests/unit/test_transfer.py`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jmpm.kernels.fusion import parts, small_sum
from jmpm.kernels.types import (
    NodeScalar,
    NodeVector,
    ParticleNodeGradients,
    ParticleNodes,
    ParticleScalar,
    ParticleStress,
    ParticleVector,
)


def scatter_to_nodes(n_nodes: int, nodes_p: jnp.ndarray, w_p: jnp.ndarray) -> jnp.ndarray:
    """Sum per-(particle, node) contributions onto the nodes.

    Args:
        n_nodes: number of grid nodes.
        nodes_p: (n_p, K) node indices (K = 4 or 9, `jmpm.kernels.types`).
        w_p: (n_p, K) or (n_p, K, d) contributions.

    Returns:
        (n_nodes,) or (n_nodes, d) nodal sums.
    """
    flat = w_p.reshape((nodes_p.size,) + w_p.shape[2:])
    return jax.ops.segment_sum(flat, nodes_p.reshape(-1), num_segments=n_nodes)


def _take(q_I, nodes_p):
    """q_I[nodes_p] for indices known to be in range (no wrapping of negative indices per element).
    The caller passes q_I through `jmpm.kernels.fusion.materialise` where it is computed from other fields,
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

    With ``share_p`` (n_p, K) (`jmpm.kernels.shape.Support.share`), also the nodal mass floor
    sum_p M_p share_Ip [Mg]: a node's mass if the material in each cell it touches were spread
    evenly over the cell (`jmpm.integrators.explicit`)."""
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
    q = _take(q_I, nodes_p)  # (n_p, K, d)
    # explicit sums over the K nodes: elementwise, so XLA fuses them into one loop
    vals = sum(N_p[:, k, None] * q[:, k] for k in range(q.shape[1]))
    grads = sum(q[:, k, :, None] * dN_p[:, k, None, :] for k in range(q.shape[1]))
    return vals, grads


# --- windowed transfers: every point's n x n block of nodes (or its 2 x 2 block of cells) moved in one
# window of one scatter or gather (`jmpm.kernels.shape.Support`), its weights kept as the per-axis factors


def _window_dims(rank: int):
    return tuple(range(1, rank))


def window_scatter(shape: tuple[int, int], anchor: jnp.ndarray, rows: jnp.ndarray, cells: tuple[int, int]) -> jnp.ndarray:
    """Sum per-point windows into a (rows, columns) field: ``rows`` (n_p, wy, wx, ...) added at
    [anchor_j + b, anchor_i + a] for every point, one scatter; (shape[0], shape[1], ...).

    Anchors lie on the grid's ``cells`` = (ny, nx) (a point's first cell); where a window from the
    last cell reaches past the field (GIMP: the node after the last, always with zero weight), the
    field is padded and the padding cut off afterwards.  The transpose (reverse mode) is
    `window_gather`: no slicing and padding per node.
    """
    wy, wx = rows.shape[1:3]
    ny, nx = shape
    tail = rows.shape[3:]
    out = jnp.zeros((max(ny, cells[0] - 1 + wy), max(nx, cells[1] - 1 + wx)) + tail, rows.dtype)
    dnums = jax.lax.ScatterDimensionNumbers(update_window_dims=_window_dims(rows.ndim), inserted_window_dims=(),
                                            scatter_dims_to_operand_dims=(0, 1))
    out = jax.lax.scatter_add(out, anchor, rows, dnums, mode=jax.lax.GatherScatterMode.PROMISE_IN_BOUNDS)
    return out if out.shape[:2] == (ny, nx) else out[:ny, :nx]


def window_gather(field: jnp.ndarray, anchor: jnp.ndarray, wy: int, wx: int, cells: tuple[int, int]) -> jnp.ndarray:
    """Each point's window of a (rows, columns, ...) field: (n_p, wy, wx, ...) = field[anchor_j + b,
    anchor_i + a] (zero past the field's edge; anchors on the grid's ``cells``), one gather."""
    tail = field.shape[2:]
    pad = (max(0, cells[0] - 1 + wy - field.shape[0]), max(0, cells[1] - 1 + wx - field.shape[1]))
    if any(pad):
        field = jnp.pad(field, ((0, pad[0]), (0, pad[1])) + ((0, 0),) * len(tail))
    dnums = jax.lax.GatherDimensionNumbers(offset_dims=_window_dims(3 + len(tail)), collapsed_slice_dims=(),
                                           start_index_map=(0, 1))
    return jax.lax.gather(field, anchor, dnums, slice_sizes=(wy, wx) + tail,
                          mode=jax.lax.GatherScatterMode.PROMISE_IN_BOUNDS)


def node_weights(sup) -> jnp.ndarray:
    """S_Ip over each point's window: (n_p, n, n) [-]."""
    return sup.Sy[:, :, None] * sup.Sx[:, None, :]


def node_weight_gradients(sup) -> jnp.ndarray:
    """grad S_Ip over each point's window: (n_p, n, n, 2) [1/m]."""
    return jnp.stack([sup.Sy[:, :, None] * sup.dSx[:, None, :], sup.dSy[:, :, None] * sup.Sx[:, None, :]], axis=3)


def to_nodes(spec, sup, rows: jnp.ndarray) -> jnp.ndarray:
    """Per-(point, window node) rows (n_p, n, n, d) summed onto the nodes: (n_nodes, d)."""
    return window_scatter((spec.ny + 1, spec.nx + 1), sup.anchor, rows, (spec.ny, spec.nx)).reshape((spec.n_nodes,) + rows.shape[3:])


def node_windows(spec, sup, q_I: jnp.ndarray) -> jnp.ndarray:
    """Each point's window of a nodal field q_I (n_nodes, d): (n_p, n, n, d)."""
    n = sup.window
    return window_gather(q_I.reshape((spec.ny + 1, spec.nx + 1) + q_I.shape[1:]), sup.anchor, n, n, (spec.ny, spec.nx))


def window_sum(a: jnp.ndarray) -> jnp.ndarray:
    """The sum of (n_p, wy, wx, ...) over each point's window, axes 1 and 2: written-out additions,
    differentiated as the reduction (`jmpm.kernels.fusion.small_sum`)."""
    return small_sum(a, (1, 2))


def interpolate(spec, sup, q_I: jnp.ndarray) -> jnp.ndarray:
    """sum_I S_Ip q_I: (n_nodes, d) -> (n_p, d)."""
    return window_sum(node_weights(sup)[..., None] * node_windows(spec, sup, q_I))


def interpolate_gradient(spec, sup, q_I: jnp.ndarray) -> jnp.ndarray:
    """(grad q)_ij = sum_I q_Ii dS_I/dx_j at the points: (n_nodes, d) -> (n_p, d, 2)."""
    return window_sum(node_windows(spec, sup, q_I)[..., None] * node_weight_gradients(sup)[:, :, :, None, :])


def interpolate_with_gradient(spec, sup, q_I: jnp.ndarray):
    """`interpolate` and `interpolate_gradient` of one nodal field from one gather: (n_p, d), (n_p, d, 2)."""
    q = node_windows(spec, sup, q_I)
    vals = window_sum(node_weights(sup)[..., None] * q)
    grads = window_sum(q[..., None] * node_weight_gradients(sup)[:, :, :, None, :])
    return vals, grads


def spread(spec, sup, w_p: jnp.ndarray) -> jnp.ndarray:
    """sum_p S_Ip w_p: point values (n_p, d) spread onto the nodes with the weights, (n_nodes, d)."""
    return to_nodes(spec, sup, node_weights(sup)[..., None] * w_p[:, None, None, :])


def mass_and_momentum(spec, sup, mass_p: ParticleScalar, v_p: ParticleVector):
    """Lumped nodal mass m_I = sum_p M_p S_Ip [Mg], momentum sum_p M_p S_Ip v_p [Mg m/s] and the
    nodal mass floor sum_p M_p share_Ip [Mg] (`jmpm.kernels.shape.Support`), one windowed scatter:
    (n_nodes,), (n_nodes, 2), (n_nodes,)."""
    mN = mass_p[:, None, None] * node_weights(sup)
    share = mass_p[:, None, None] * (sup.gy[:, :, None] * sup.gx[:, None, :])
    rows = jnp.stack([mN, mN * v_p[:, None, None, 0], mN * v_p[:, None, None, 1], share], axis=3)
    nodal = to_nodes(spec, sup, rows)
    return nodal[:, 0], nodal[:, 1:3], nodal[:, 3]


def internal_force(spec, sup, vol_p: ParticleScalar, sigma_p: ParticleStress, body_y=None,
                   radius_p=None) -> jnp.ndarray:
    """Nodal internal force sum_p -V_p sigma_p . grad S_Ip [kN/m] of stored stresses (n_p, 4) =
    (xx, yy, xy, zz), plus, with ``body_y`` (n_p,) [kN/m], the vertical point forces spread with the
    weights S_Ip (the weight of layered soil); one windowed scatter: (n_nodes, 2).

    Axisymmetric (``radius_p`` (n_p,) [m], the points' radii; V_p per radian [m3/rad], the forces
    [kN/rad]): the hoop stress's radial force -V_p sigma_zz S_Ip / r_p joins the radial row."""
    dx, dy = parts(node_weight_gradients(sup))
    s = -vol_p[:, None, None]
    sxx, syy, sxy, szz = (q[:, None, None] for q in parts(sigma_p))
    fy = s * (sxy * dx + syy * dy)
    if body_y is not None:
        fy = fy + body_y[:, None, None] * node_weights(sup)
    fx = s * (sxx * dx + sxy * dy)
    if radius_p is not None:
        fx = fx + (s * szz / radius_p[:, None, None]) * node_weights(sup)
    return to_nodes(spec, sup, jnp.stack([fx, fy], axis=3))


def _cell_window(sup) -> int:
    return 2 if sup.n_pieces == 4 else 1


def pieces_to_cells(spec, sup, rows: jnp.ndarray) -> jnp.ndarray:
    """Per-(point, piece) rows (n_p, P, d) summed over the pieces in each cell: (n_cells, d)."""
    w = _cell_window(sup)
    rows = rows.reshape((rows.shape[0], w, w) + rows.shape[2:])  # piece a + 2 b -> [b, a]
    return window_scatter((spec.ny, spec.nx), sup.anchor, rows, (spec.ny, spec.nx)).reshape((spec.n_cells,) + rows.shape[3:])


def cells_at_pieces(spec, sup, q_E: jnp.ndarray) -> jnp.ndarray:
    """A cell field q_E (n_cells, ...) read at each point's pieces: (n_p, P, ...)."""
    w = _cell_window(sup)
    q = window_gather(q_E.reshape((spec.ny, spec.nx) + q_E.shape[1:]), sup.anchor, w, w, (spec.ny, spec.nx))
    return q.reshape((q.shape[0], w * w) + q.shape[3:])
