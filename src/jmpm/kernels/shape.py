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

from jmpm.kernels.fusion import materialise, small_sum
from jmpm.kernels.grid import GridSpec
from jmpm.kernels.pytree import pytree, static
from jmpm.problem.options import SHAPE_FUNCTIONS

# the pieces (a, b) of a point's domain, piece a + 2 b in cell (j0 + b, i0 + a): one for "linear", 2 x 2 for "gimp"
_PIECES = {False: ((0, 0),), True: ((0, 0), (1, 0), (0, 1), (1, 1))}


@pytree
class Support:
    """The grid support of every material point for one step, kept in the separable form.

    Point level: each point talks to a window of n x n nodes (n = 2 for "linear", 3 for "gimp"),
    the block anchored at node ``anchor`` = (j0, i0) (row, column; int32 (n_p, 2)), and its weight
    for node (j0 + b, i0 + a) is Sy[b] Sx[a] (the hat functions are separable):
    Sx, Sy: (n_p, n) the mean of each axis's hat functions over the point's domain [-];
    dSx, dSy: (n_p, n) the mean of their slopes [1/m];
    gx, gy: (n_p, n) each axis's even spread over the pieces' cells (``share`` below) [-].
    The flat views ``nodes`` (n_p, K = n^2), ``N`` (n_p, K), ``dN`` (n_p, K, 2) and ``share``
    (n_p, K) are computed from them on demand (row-major, x fastest; a window node beyond the
    grid's last column or row, whose weight is always 0, is folded onto the last).

    Piece level (P = 1 or 4 = 2 x 2): the pieces lie in the cells of the window of cells anchored
    at cell (j0, i0) (cell (j0 + b, i0 + a) for piece a + 2 b); frac: (n_p, P) f_pk [-];
    centre: (n_p, P, 2) centroids [m]; ``cell``: (n_p, P) their flat cell indices (on demand).
    (A cell's coupling G_EI = sum over its pieces of V_p f_pk grad N_I(c_pk) is V_E grad N_I at the
    cell's material centroid, grad N_I being affine in a cell: `cell_gradients`.)

    outside: (n_p,) True where a point lies beyond the grid.  nx, ny: the grid's cells per axis.
    """

    anchor: jnp.ndarray
    Sx: jnp.ndarray
    dSx: jnp.ndarray
    Sy: jnp.ndarray
    dSy: jnp.ndarray
    gx: jnp.ndarray
    gy: jnp.ndarray
    frac: jnp.ndarray
    centre: jnp.ndarray
    outside: jnp.ndarray
    nx: int = static()
    ny: int = static()

    @property
    def n_pieces(self) -> int:
        return self.frac.shape[1]

    @property
    def window(self) -> int:
        """Nodes per axis of a point's window (2 or 3)."""
        return self.Sx.shape[1]

    @property
    def nodes(self) -> jnp.ndarray:
        n = self.window
        ia = jnp.minimum(self.anchor[:, 1:2] + jnp.arange(n, dtype=jnp.int32)[None, :], self.nx)
        jb = jnp.minimum(self.anchor[:, 0:1] + jnp.arange(n, dtype=jnp.int32)[None, :], self.ny)
        return (jb[:, :, None] * (self.nx + 1) + ia[:, None, :]).reshape(-1, n * n)

    @property
    def N(self) -> jnp.ndarray:
        return (self.Sy[:, :, None] * self.Sx[:, None, :]).reshape(-1, self.window ** 2)

    @property
    def dN(self) -> jnp.ndarray:
        k = self.window ** 2
        return jnp.stack([(self.Sy[:, :, None] * self.dSx[:, None, :]).reshape(-1, k),
                          (self.dSy[:, :, None] * self.Sx[:, None, :]).reshape(-1, k)], axis=2)

    @property
    def share(self) -> jnp.ndarray:
        return (self.gy[:, :, None] * self.gx[:, None, :]).reshape(-1, self.window ** 2)

    @property
    def cell(self) -> jnp.ndarray:
        pick = _PIECES[self.n_pieces == 4]
        j0, i0 = self.anchor[:, 0], self.anchor[:, 1]
        return jnp.stack([jnp.minimum(j0 + b, self.ny - 1) * self.nx + jnp.minimum(i0 + a, self.nx - 1)
                          for a, b in pick], axis=1)


def _axis(lo_grid, n_cells, h, x, half):
    """One axis of the support of the intervals [x - half, x + half] (half <= h / 2; 0: a point).

    Returns (per point): the first cell i0 (float), the pieces' fractions f (2, n), centres c (2, n),
    the node weights S (3, n) and gradients dS (3, n) of nodes i0, i0 + 1, i0 + 2 (the mean of
    the hat functions over the interval and of their slopes), and whether the point left the row."""
    hi_grid = lo_grid + n_cells * h
    outside = (x < lo_grid) | (x > hi_grid)  # the point itself (its domain is clipped at the grid's edge)
    a, b = jnp.clip(x - half, lo_grid, hi_grid), jnp.clip(x + half, lo_grid, hi_grid)
    length = b - a
    i0 = jnp.clip(jnp.floor((a - lo_grid) / h), 0, n_cells - 1)
    face = lo_grid + (i0 + 1) * h
    m = jnp.minimum(b, face)
    f0 = jnp.where(length > 0, (m - a) / jnp.where(length > 0, length, 1.0), 1.0)
    f1 = 1.0 - f0
    c0 = jnp.where(length > 0, 0.5 * (a + m), jnp.clip(x, lo_grid, hi_grid))
    c1 = 0.5 * (face + jnp.maximum(b, face))
    xi0 = (c0 - (face - h)) / h  # local coordinate of each piece's centre in its cell
    xi1 = (c1 - face) / h
    S = jnp.stack([f0 * (1 - xi0), f0 * xi0 + f1 * (1 - xi1), f1 * xi1])
    dS = jnp.stack([-f0, f0 - f1, f1]) / h
    return i0, jnp.stack([f0, f1]), jnp.stack([c0, c1]), S, dS, outside


def domain_half_lengths(spec: GridSpec, F_p, vol0_p, vol_p):
    """Half-extents (n_p, 2) [m] of each point's GIMP domain: the box around F times the initial
    square, scaled to the current volume, at most half a cell."""
    half0 = 0.5 * jnp.sqrt(vol0_p)
    ext = small_sum(jnp.abs(F_p), 2) * half0[:, None]  # (|F_xx| + |F_xy|, |F_yx| + |F_yy|) l0 / 2
    scale = jnp.sqrt(vol_p / jnp.maximum(4.0 * ext[:, 0] * ext[:, 1], 1e-300))
    return jnp.minimum(ext * scale[:, None], 0.5 * spec.h)


def support(kind: str, spec: GridSpec, x_p, F_p, vol0_p, vol_p, token=None) -> Support:
    """The `Support` of points at x_p (n_p, 2) with deformation gradients F_p (n_p, 2, 2) and
    initial / current volumes (n_p,), for shape functions `kind` ("gimp" or "linear").

    Both are tensor products of one-dimensional supports (the hat functions are separable): a
    point's weight for node (i0 + a, j0 + b) is Sx[a] Sy[b], its gradient (dSx[a] Sy[b], Sx[a] dSy[b])."""
    if kind not in SHAPE_FUNCTIONS:
        raise ValueError(f"unknown shape functions {kind!r}")
    gimp = kind == "gimp"
    half = domain_half_lengths(spec, F_p, vol0_p, vol_p) if gimp else jnp.zeros_like(x_p)
    i0, fx, cx, Sx, dSx, out_x = _axis(spec.x0, spec.nx, spec.h, x_p[:, 0], half[:, 0])
    j0, fy, cy, Sy, dSy, out_y = _axis(spec.y0, spec.ny, spec.h, x_p[:, 1], half[:, 1])
    if token is not None:  # per-point values, read once per node and piece: computed once (`jmpm.kernels.fusion`)
        i0, fx, cx, Sx, dSx, out_x, j0, fy, cy, Sy, dSy, out_y = materialise(
            (i0, fx, cx, Sx, dSx, out_x, j0, fy, cy, Sy, dSy, out_y), token)
    n_ax = 3 if gimp else 2  # nodes per axis (a point's third node always has weight 0)
    Sx, dSx, Sy, dSy = Sx[:n_ax].T, dSx[:n_ax].T, Sy[:n_ax].T, dSy[:n_ax].T  # (n_p, n_ax)
    # each piece spreads evenly: half of its fraction to each of its two nodes per axis
    gx = jnp.stack([fx[0], fx[0] + fx[1], fx[1]] if gimp else [fx[0], fx[0]], axis=1) * 0.5
    gy = jnp.stack([fy[0], fy[0] + fy[1], fy[1]] if gimp else [fy[0], fy[0]], axis=1) * 0.5
    # piece level: pieces (a, b), a, b in {0, 1} (one piece, a = b = 0, for "linear")
    pick = _PIECES[gimp]
    frac = jnp.stack([fx[a] * fy[b] for a, b in pick], axis=1)
    centre = jnp.stack([jnp.stack([cx[a], cy[b]], axis=1) for a, b in pick], axis=1)
    anchor = jnp.stack([j0, i0], axis=1).astype(jnp.int32)
    sup = Support(anchor=anchor, Sx=Sx, dSx=dSx, Sy=Sy, dSy=dSy, gx=gx, gy=gy, frac=frac, centre=centre,
                  outside=out_x | out_y, nx=spec.nx, ny=spec.ny)
    return sup if token is None else materialise(sup, token)


def cell_gradients(spec: GridSpec, offset_E) -> jnp.ndarray:
    """grad N_I of each cell's four nodes (`jmpm.kernels.grid.LOCAL_NODES` order) at local coordinates
    offset_E (n_cells, 2) in [0, 1]^2: (n_cells, 4, 2) [1/m]."""
    xi, eta = offset_E[:, 0], offset_E[:, 1]
    dNdx = jnp.stack([-(1 - eta), 1 - eta, eta, -eta], axis=1) / spec.h
    dNdy = jnp.stack([-(1 - xi), -xi, xi, 1 - xi], axis=1) / spec.h
    return jnp.stack([dNdx, dNdy], axis=2)


def cell_values(offset_E) -> jnp.ndarray:
    """N_I of each cell's four nodes (`jmpm.kernels.grid.LOCAL_NODES` order, as `cell_gradients`) at
    local coordinates offset_E (n_cells, 2) in [0, 1]^2: (n_cells, 4) [-]."""
    xi, eta = offset_E[:, 0], offset_E[:, 1]
    return jnp.stack([(1 - xi) * (1 - eta), xi * (1 - eta), xi * eta, (1 - xi) * eta], axis=1)


__all__ = ["SHAPE_FUNCTIONS", "Support", "support", "domain_half_lengths", "cell_gradients", "cell_values"]
