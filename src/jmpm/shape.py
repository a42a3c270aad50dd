"""Where a material point sits on the grid: its shape functions ("linear" or "gimp").

A step needs, for every material point p, the nodes it talks to with the weights S_Ip (mass,
momentum, interpolation) and gradients grad S_Ip (internal force, strain increment), and, for the
cell-centred pore pressure, how its volume is shared among the cells.  Both come from one
`Support` value, built from the point's *pieces*: the parts of its domain that fall in one cell
each.  A piece k of point p carries the fraction f_pk of the point's volume, lies in cell E_pk
and has its centroid at c_pk; with the bilinear (Q4) functions N_I of that cell,

    S_Ip = sum_k f_pk N_I(c_pk),    grad S_Ip = sum_k f_pk grad N_I(c_pk).

* ``"linear"``: the paper's MPM (one piece, the point itself: f = 1, c = x_p).  When a point
  crosses a cell face its gradients jump (the cell-crossing error), and a cell's volume changes
  by a whole point's volume at once.
* ``"gimp"``: the generalised interpolation material point method with a rectangular domain per
  point (Bardenhagen and Kober 2004; the domain follows the deformation, as in cpGIMP, Sadeghirad
  et al. 2011).  The domain is the axis-aligned box with the extents of the deformed square
  ``F [-l0/2, l0/2]^2`` (l0 = sqrt of the initial volume), scaled to the point's current volume
  and capped at one cell per axis, so it spans at most 2 x 2 cells: four pieces.  N_I is bilinear
  and separable, so its mean over a rectangular piece is its value at the piece's centre, and the
  mean of grad N_I (affine in each cell) also: the sums above are the exact GIMP integrals.  The
  weights and gradients are continuous as a point crosses a face, and each cell's material volume
  ``V_E = sum_pk f_pk V_p`` follows the material actually in the cell (a surface cell half full
  holds half a cell of material), which is what the cell pressure's storage, its drained
  distance to a moving surface and its coupling G_EI are built from.
"""

from __future__ import annotations

import jax.numpy as jnp

from ._pytree import pytree
from .grid import GridSpec
from .options import SHAPE_FUNCTIONS


@pytree
class Support:
    """The grid support of every material point for one step (P pieces per point).

    nodes: (n_p, P, 4) int32 nodes of each piece's cell.
    N: (n_p, P, 4) f_pk N_I(c_pk) [-] (summed over pieces and nodes: 1).
    dN: (n_p, P, 4, 2) f_pk grad N_I(c_pk) [1/m].
    cell: (n_p, P) int32 cell of each piece.
    frac: (n_p, P) f_pk, the fraction of the point's volume in each piece [-].
    centre: (n_p, P, 2) piece centroids [m].
    outside: (n_p,) True where the point (or its domain) reaches beyond the grid.
    """

    nodes: jnp.ndarray
    N: jnp.ndarray
    dN: jnp.ndarray
    cell: jnp.ndarray
    frac: jnp.ndarray
    centre: jnp.ndarray
    outside: jnp.ndarray

    @property
    def n_pieces(self) -> int:
        return self.cell.shape[1]

    def flat(self):
        """(nodes (n_p, 4P), S (n_p, 4P), grad S (n_p, 4P, 2)): the point-level weights, with a
        node that two pieces share listed twice (the sums are the same)."""
        n_p = self.cell.shape[0]
        return (self.nodes.reshape(n_p, -1), self.N.reshape(n_p, -1), self.dN.reshape(n_p, -1, 2))


def _q4(spec: GridSpec, ij, x):
    """Bilinear values (.., 4) and gradients (.., 4, 2) at points x (.., 2) of cells (i, j) = ij (.., 2)."""
    origin = jnp.array([spec.x0, spec.y0], dtype=x.dtype)
    loc = (x - origin) / spec.h - ij
    xi, eta = loc[..., 0], loc[..., 1]
    N = jnp.stack([(1 - xi) * (1 - eta), xi * (1 - eta), xi * eta, (1 - xi) * eta], axis=-1)
    dNdx = jnp.stack([-(1 - eta), 1 - eta, eta, -eta], axis=-1) / spec.h
    dNdy = jnp.stack([-(1 - xi), -xi, xi, 1 - xi], axis=-1) / spec.h
    return N, jnp.stack([dNdx, dNdy], axis=-1)


def _axis_pieces(lo_grid, n_cells, h, x, half):
    """The two pieces of the interval [x - half, x + half] (half <= h / 2) on a row of cells:
    cell index (2, n) float, fraction (2, n), centre (2, n); and whether it left the row."""
    hi_grid = lo_grid + n_cells * h
    a, b = x - half, x + half
    outside = (a < lo_grid - 1e-9 * h) | (b > hi_grid + 1e-9 * h)
    a, b = jnp.clip(a, lo_grid, hi_grid), jnp.clip(b, lo_grid, hi_grid)
    length = b - a
    i0 = jnp.clip(jnp.floor((a - lo_grid) / h), 0, n_cells - 1)
    face = lo_grid + (i0 + 1) * h
    m = jnp.minimum(b, face)
    safe = jnp.where(length > 0, length, 1.0)
    f0 = jnp.where(length > 0, (m - a) / safe, 1.0)
    c0 = jnp.where(length > 0, 0.5 * (a + m), a)
    c1 = 0.5 * (face + jnp.maximum(b, face))
    i1 = jnp.minimum(i0 + 1, n_cells - 1)
    c1 = jnp.where(i1 > i0, c1, face)  # no second cell: a zero piece on the last face
    return jnp.stack([i0, i1]), jnp.stack([f0, 1 - f0]), jnp.stack([c0, c1]), outside


def domain_half_lengths(spec: GridSpec, F_p, vol0_p, vol_p):
    """Half-extents (n_p, 2) [m] of each point's GIMP domain: the box around F times the initial
    square, scaled to the current volume, at most half a cell."""
    half0 = 0.5 * jnp.sqrt(vol0_p)
    ext = jnp.abs(F_p).sum(axis=2) * half0[:, None]  # (|F_xx| + |F_xy|, |F_yx| + |F_yy|) l0 / 2
    scale = jnp.sqrt(vol_p / jnp.maximum(4.0 * ext[:, 0] * ext[:, 1], 1e-300))
    return jnp.minimum(ext * scale[:, None], 0.5 * spec.h)


def support(kind: str, spec: GridSpec, cell_nodes, x_p, F_p, vol0_p, vol_p) -> Support:
    """The `Support` of points at x_p (n_p, 2) with deformation gradients F_p (n_p, 2, 2) and
    initial / current volumes (n_p,), for shape functions `kind` ("gimp" or "linear")."""
    n_p = x_p.shape[0]
    if kind == "linear":
        s = (x_p - jnp.array([[spec.x0, spec.y0]], dtype=x_p.dtype)) / spec.h
        ij = jnp.clip(jnp.floor(s), 0, jnp.array([[spec.nx - 1, spec.ny - 1]], dtype=x_p.dtype))
        outside = jnp.any((s < 0) | (s > jnp.array([[spec.nx, spec.ny]], dtype=x_p.dtype)), axis=1)
        cell = (ij[:, 1] * spec.nx + ij[:, 0]).astype(jnp.int32)[:, None]
        N, dN = _q4(spec, ij, x_p)
        return Support(nodes=cell_nodes[cell], N=N[:, None], dN=dN[:, None], cell=cell,
                       frac=jnp.ones((n_p, 1), x_p.dtype), centre=x_p[:, None], outside=outside)
    if kind != "gimp":
        raise ValueError(f"unknown shape functions {kind!r}")
    half = domain_half_lengths(spec, F_p, vol0_p, vol_p)
    ix, fx, cx, out_x = _axis_pieces(spec.x0, spec.nx, spec.h, x_p[:, 0], half[:, 0])
    iy, fy, cy, out_y = _axis_pieces(spec.y0, spec.ny, spec.h, x_p[:, 1], half[:, 1])
    # pieces (a, b) for a, b in {0, 1}: x piece a, y piece b -> (n_p, 4)
    pick = ((0, 0), (1, 0), (0, 1), (1, 1))
    i = jnp.stack([ix[a] for a, _ in pick], axis=1)
    j = jnp.stack([iy[b] for _, b in pick], axis=1)
    frac = jnp.stack([fx[a] * fy[b] for a, b in pick], axis=1)
    centre = jnp.stack([jnp.stack([cx[a], cy[b]], axis=1) for a, b in pick], axis=1)
    ij = jnp.stack([i, j], axis=2)
    N, dN = _q4(spec, ij, centre)
    cell = (j * spec.nx + i).astype(jnp.int32)
    return Support(nodes=cell_nodes[cell], N=frac[..., None] * N, dN=frac[..., None, None] * dN, cell=cell, frac=frac,
                   centre=centre, outside=out_x | out_y)


__all__ = ["SHAPE_FUNCTIONS", "Support", "support", "domain_half_lengths"]
