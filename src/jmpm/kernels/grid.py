"""Background grid: node and cell numbering, bilinear (Q4) shape functions, cell lookup.

Numbering on a grid of nx x ny square cells of size h with lower-left corner (x0, y0):

* node (i, j), 0 <= i <= nx, 0 <= j <= ny, has index ``I = j (nx + 1) + i``;
* cell (i, j), 0 <= i < nx, 0 <= j < ny, has index ``E = j nx + i``, centre
  ``(x0 + (i + 1/2) h, y0 + (j + 1/2) h)``;
* the nodes of cell (i, j), counter-clockwise from its lower-left corner, are
  ``(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)``.

A point is looked up in the cell that contains it; a point on the grid's outer edge is taken by the
edge cell (the index is clipped), and `outside` reports points beyond it.

This module is the one grid vocabulary of the package: the wall/face order `WALLS` (left, right,
bottom, top: also the order of drainage flags and of a cell's four faces), the local-node table
`LOCAL_NODES`, the neighbour shifts `neighbour` and `shifted`, the lookup `cell_of` and the wall
nodes `wall_nodes`; the pressure operators, the multigrid, the discretisation and the FEM mesh use
these rather than their own copies.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jmpm.kernels.pytree import pytree, static

WALLS = ("left", "right", "bottom", "top")  # walls of the grid = faces of a cell, in this order
WALL_NORMAL_AXIS = {"left": 0, "right": 0, "bottom": 1, "top": 1}
# local node k of a cell -> (dj, di) of that node from the cell's lower-left node (counter-clockwise)
LOCAL_NODES = ((0, 0), (0, 1), (1, 1), (1, 0))


@pytree
class GridSpec:
    """Static description of the background grid (all fields static: it fixes shapes)."""

    nx: int = static()
    ny: int = static()
    h: float = static()
    x0: float = static()
    y0: float = static()

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny

    @property
    def n_nodes(self) -> int:
        return (self.nx + 1) * (self.ny + 1)

    def cell_nodes(self) -> np.ndarray:
        """(n_cells, 4) node indices of each cell, counter-clockwise from lower left (`LOCAL_NODES`)."""
        j, i = np.divmod(np.arange(self.n_cells), self.nx)
        n0 = j * (self.nx + 1) + i
        return np.stack([n0 + dj * (self.nx + 1) + di for dj, di in LOCAL_NODES], axis=1).astype(np.int32)

    def wall_nodes(self) -> dict:
        """{wall: (n_nodes,) bool} the nodes on each grid wall."""
        xy = self.node_xy()
        tol = 1e-9 * self.h
        return {"left": np.abs(xy[:, 0] - self.x0) < tol, "right": np.abs(xy[:, 0] - (self.x0 + self.nx * self.h)) < tol,
                "bottom": np.abs(xy[:, 1] - self.y0) < tol, "top": np.abs(xy[:, 1] - (self.y0 + self.ny * self.h)) < tol}

    def node_xy(self) -> np.ndarray:
        """(n_nodes, 2) node coordinates [m]."""
        j, i = np.divmod(np.arange(self.n_nodes), self.nx + 1)
        return np.stack([self.x0 + i * self.h, self.y0 + j * self.h], axis=1)

    def cell_centres(self) -> np.ndarray:
        """(n_cells, 2) cell-centre coordinates [m]."""
        j, i = np.divmod(np.arange(self.n_cells), self.nx)
        return np.stack([self.x0 + (i + 0.5) * self.h, self.y0 + (j + 0.5) * self.h], axis=1)


def cell_of(spec: GridSpec, x: jnp.ndarray):
    """The cell lookup: (n, 2) points [m] -> s (grid coordinates in cell sizes), ij (clipped cell
    column and row, float) and the cell index E (int32)."""
    s = (x - jnp.array([[spec.x0, spec.y0]], dtype=x.dtype)) / spec.h
    ij = jnp.clip(jnp.floor(s), 0, jnp.array([[spec.nx - 1, spec.ny - 1]], dtype=x.dtype))
    cell = (ij[:, 1] * spec.nx + ij[:, 0]).astype(jnp.int32)
    return s, ij, cell


def neighbour(q: jnp.ndarray, face: int, fill=0) -> jnp.ndarray:
    """Value of the neighbour across `face` (index into `WALLS`) for every cell of a (ny, nx) field;
    `fill` outside the grid."""
    if face == 0:
        return jnp.pad(q, ((0, 0), (1, 0)), constant_values=fill)[:, :-1]
    if face == 1:
        return jnp.pad(q, ((0, 0), (0, 1)), constant_values=fill)[:, 1:]
    if face == 2:
        return jnp.pad(q, ((1, 0), (0, 0)), constant_values=fill)[:-1, :]
    return jnp.pad(q, ((0, 1), (0, 0)), constant_values=fill)[1:, :]


def shifted(q, dy: int, dx: int):
    """out[j, i] = q[j + dy, i + dx] (zero outside) for a (ny, nx, ...) array."""
    ny, nx = q.shape[:2]
    pad = [(max(-dy, 0), max(dy, 0)), (max(-dx, 0), max(dx, 0))] + [(0, 0)] * (q.ndim - 2)
    qp = jnp.pad(q, pad)
    j0, i0 = max(dy, 0), max(dx, 0)
    return qp[j0:j0 + ny, i0:i0 + nx]


def locate(spec: GridSpec, x: jnp.ndarray):
    """Cell lookup and Q4 shape functions at points.

    Args:
        spec: the grid.
        x: (n, 2) point coordinates [m].

    Returns:
        cell: (n,) int32 cell index E.
        N: (n, 4) shape-function values of the cell's four nodes [-].
        dN: (n, 4, 2) shape-function gradients [1/m].
        outside: (n,) bool, True where a point lies beyond the grid.
    """
    s, ij, cell = cell_of(spec, x)
    outside = jnp.any((s < 0) | (s > jnp.array([[spec.nx, spec.ny]], dtype=x.dtype)), axis=1)
    xi, eta = (s - ij)[:, 0], (s - ij)[:, 1]
    N = jnp.stack([(1 - xi) * (1 - eta), xi * (1 - eta), xi * eta, (1 - xi) * eta], axis=1)
    dNdx = jnp.stack([-(1 - eta), 1 - eta, eta, -eta], axis=1) / spec.h
    dNdy = jnp.stack([-(1 - xi), -xi, xi, 1 - xi], axis=1) / spec.h
    return cell, N, jnp.stack([dNdx, dNdy], axis=2), outside
