"""Background grid: node and cell numbering, bilinear (Q4) shape functions, cell lookup.

Numbering on a grid of nx x ny square cells of size h with lower-left corner (x0, y0):

* node (i, j), 0 <= i <= nx, 0 <= j <= ny, has index ``I = j (nx + 1) + i``;
* cell (i, j), 0 <= i < nx, 0 <= j < ny, has index ``E = j nx + i``, centre
  ``(x0 + (i + 1/2) h, y0 + (j + 1/2) h)``;
* the nodes of cell (i, j), counter-clockwise from its lower-left corner, are
  ``(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)``.

A point is looked up in the cell that contains it; a point on the grid's outer edge is taken by the
edge cell (the index is clipped), and `outside` reports points beyond it.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._pytree import pytree, static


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
        """(n_cells, 4) node indices of each cell, counter-clockwise from lower left."""
        j, i = np.divmod(np.arange(self.n_cells), self.nx)
        n0 = j * (self.nx + 1) + i
        return np.stack([n0, n0 + 1, n0 + self.nx + 2, n0 + self.nx + 1], axis=1).astype(np.int32)

    def node_xy(self) -> np.ndarray:
        """(n_nodes, 2) node coordinates [m]."""
        j, i = np.divmod(np.arange(self.n_nodes), self.nx + 1)
        return np.stack([self.x0 + i * self.h, self.y0 + j * self.h], axis=1)

    def cell_centres(self) -> np.ndarray:
        """(n_cells, 2) cell-centre coordinates [m]."""
        j, i = np.divmod(np.arange(self.n_cells), self.nx)
        return np.stack([self.x0 + (i + 0.5) * self.h, self.y0 + (j + 0.5) * self.h], axis=1)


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
    s = (x - jnp.array([[spec.x0, spec.y0]], dtype=x.dtype)) / spec.h
    ij = jnp.clip(jnp.floor(s), 0, jnp.array([[spec.nx - 1, spec.ny - 1]], dtype=x.dtype))
    outside = jnp.any((s < 0) | (s > jnp.array([[spec.nx, spec.ny]], dtype=x.dtype)), axis=1)
    xi, eta = (s - ij)[:, 0], (s - ij)[:, 1]
    cell = (ij[:, 1] * spec.nx + ij[:, 0]).astype(jnp.int32)
    N = jnp.stack([(1 - xi) * (1 - eta), xi * (1 - eta), xi * eta, (1 - xi) * eta], axis=1)
    dNdx = jnp.stack([-(1 - eta), 1 - eta, eta, -eta], axis=1) / spec.h
    dNdy = jnp.stack([-(1 - xi), -xi, xi, 1 - xi], axis=1) / spec.h
    return cell, N, jnp.stack([dNdx, dNdy], axis=2), outside
