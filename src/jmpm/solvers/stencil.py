"""The implicit step's Jacobian as a structured-grid stencil, and a block preconditioner for its u-p
saddle-point system, all in JAX (no host solver): the iterative path of the Newton steps
(``jmpm.GMRES(preconditioner=jmpm.Multigrid())``, `jmpm.integrators.implicit`).

The unknowns are x = (du, p): the nodal displacement increments du [m] (node-major, x and y; nodes
(ny + 1, nx + 1)) and the cell pressures p [kPa] (cells (ny, nx)).  The coloured Jacobian comes
compressed: ``vals`` (n_seeds, n) with ``cols`` (n_seeds, n), ``J x = sum_k vals[k] * x[cols[k]]``
(`compressed_matvec`: an ELL-format product).  `layout` maps it (static numpy indices) onto
stencils:

* K (n_off, ny + 1, nx + 1, 2, 2): the displacement block, 2 x 2 node blocks over the node offsets
  of the colouring's reach (`jmpm.solvers.multigrid.offsets`);
* the pressure couplings over a cell's four nodes (`jmpm.kernels.grid.LOCAL_NODES`), Gup (4, ny, nx,
  2): J[node comp, cell] and Gpu (4, ny, nx, 2): J[cell, node comp] (the u-p and p-u blocks: -G and
  -G^T in the implicit step's signs, couplings beyond a cell's nodes left out);
* Jpp (9, ny, nx): the cell-cell block, 9-point (wider couplings left out).

The preconditioner (`build_saddle`, applied by `apply_saddle`) is block upper triangular,

    M^-1 = [[K, Jup], [0, S]]^-1,    S = Jpp - Gpu diag(K)^-1 Gup   (the approximate Schur complement)

with K^-1 one cycle of geometric multigrid on the node blocks (every other node per axis, bilinear
interpolation, Galerkin coarse operators: `jmpm.solvers.multigrid.build_geometric`; aggregation with
the three rigid-body modes as the near-null space, `build_aggregation`, on request) and S^-1 one
cycle of the explicit mode's pressure multigrid on -S (constant and checkerboard
coarse vectors; -S = S_storage + dt T + jump + G^T diag(K)^-1 G is symmetric positive definite
for linear elasticity).  The held node components (``keep`` 0: walls, massless nodes, whose rows
are the identity) are taken out of K (identity rows and columns) and of the coarse spaces.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from jmpm.kernels.grid import LOCAL_NODES, shifted
from jmpm.kernels.pytree import pytree, static
from jmpm.solvers import multigrid as mg


def compressed_matvec(vals, cols, x):
    """y = J x for a compressed Jacobian: y_r = sum_k vals[k, r] x[cols[k, r]] (one gather-multiply-
    reduce; vals (n_seeds, n), cols (n_seeds, n) int, x (n,))."""
    return jnp.sum(vals * x[cols], axis=0)


def compressed_rmatvec(vals, cols, y):
    """x = J^T y for a compressed Jacobian (`compressed_matvec`): each entry scattered to its column."""
    return jnp.zeros_like(y).at[cols.ravel()].add((vals * y[None, :]).ravel())


def layout(cols, valid, nx: int, ny: int, node_reach: int, with_pressure: bool) -> dict:
    """Indices into ``concat(vals.ravel(), [0])`` that put the compressed Jacobian onto its stencils
    (module docstring; the last index, vals.size, reads the appended zero where an entry is absent).

    Args:
        cols, valid: the colouring's columns and valid entries (n_seeds, n) (`jacobian_pattern`).
        nx, ny: cells per axis.  node_reach: the node offsets K keeps (the colouring's reach).
        with_pressure: whether there are cell pressures after du.

    Returns:
        {"uu": (n_off, ny + 1, nx + 1, 2, 2)} and, with pressures, "up", "pu" (4, ny, nx, 2) and
        "pp" (9, ny, nx), int64 numpy arrays.
    """
    n_seeds, n = cols.shape
    n2 = 2 * (nx + 1) * (ny + 1)
    k, r = np.nonzero(valid)
    c = cols[k, r]
    flat = k * n + r
    absent = n_seeds * n

    def node(q):
        j, i = np.divmod(q // 2, nx + 1)
        return j, i, q % 2

    def cell(q):
        j, i = np.divmod(q - n2, nx)
        return j, i

    R = node_reach
    out = {}
    uu = np.full((2 * R + 1, 2 * R + 1, ny + 1, nx + 1, 2, 2), absent, np.int64)
    s = (r < n2) & (c < n2)
    rj, ri, rc = node(r[s])
    cj, ci, cc = node(c[s])
    ok = (np.abs(cj - rj) <= R) & (np.abs(ci - ri) <= R)
    uu[(cj - rj + R)[ok], (ci - ri + R)[ok], rj[ok], ri[ok], rc[ok], cc[ok]] = flat[s][ok]
    out["uu"] = uu.reshape((2 * R + 1) ** 2, ny + 1, nx + 1, 2, 2)
    if not with_pressure:
        return out
    local = {d: l_ for l_, d in enumerate(LOCAL_NODES)}

    def local_index(dj, di):
        return np.array([local.get((a, b), -1) for a, b in zip(dj, di)], np.int64)

    up = np.full((4, ny, nx, 2), absent, np.int64)
    s = (r < n2) & (c >= n2)
    rj, ri, rc = node(r[s])
    cj, ci = cell(c[s])
    lo = local_index(rj - cj, ri - ci)
    ok = lo >= 0
    up[lo[ok], cj[ok], ci[ok], rc[ok]] = flat[s][ok]
    pu = np.full((4, ny, nx, 2), absent, np.int64)
    s = (r >= n2) & (c < n2)
    rj, ri = cell(r[s])
    cj, ci, cc = node(c[s])
    lo = local_index(cj - rj, ci - ri)
    ok = lo >= 0
    pu[lo[ok], rj[ok], ri[ok], cc[ok]] = flat[s][ok]
    pp = np.full((3, 3, ny, nx), absent, np.int64)
    s = (r >= n2) & (c >= n2)
    rj, ri = cell(r[s])
    cj, ci = cell(c[s])
    ok = (np.abs(cj - rj) <= 1) & (np.abs(ci - ri) <= 1)
    pp[(cj - rj + 1)[ok], (ci - ri + 1)[ok], rj[ok], ri[ok]] = flat[s][ok]
    out.update(up=up, pu=pu, pp=pp.reshape(9, ny, nx))
    return out


@pytree
class Saddle:
    """The block preconditioner of the u-p system (module docstring): the displacement block's
    multigrid hierarchy, the pressure Schur complement's hierarchy (None without pressures), the
    u-p couplings Gup (4, ny, nx, 2) and the moving node components keep (ny + 1, nx + 1, 2)."""

    u: mg.Hierarchy
    p: mg.Hierarchy | None
    gup: jnp.ndarray | None
    keep: jnp.ndarray
    nx: int = static()
    ny: int = static()


def rigid_body_modes(nx: int, ny: int, keep, dtype):
    """The near-null space of 2-D elasticity on the node components, (ny + 1, nx + 1, 2, 3): the two
    translations and the rotation about the grid's centre (coordinates in cells), zero on the held
    components."""
    j, i = np.meshgrid(np.arange(ny + 1) - ny / 2, np.arange(nx + 1) - nx / 2, indexing="ij")
    Z = np.zeros((ny + 1, nx + 1, 2, 3))
    Z[..., 0, 0] = 1.0
    Z[..., 1, 1] = 1.0
    Z[..., 0, 2] = -j
    Z[..., 1, 2] = i
    return jnp.asarray(Z, dtype) * keep[..., None]


def build_saddle(vals, index: dict, keep, solved, nx: int, ny: int, dense_max: int = 48, cycle_kind: str = "W",
                 sweeps: int = 1, **displacement) -> Saddle:
    """The block preconditioner from compressed Jacobian values (module docstring).

    Args:
        vals: (n_seeds, n) the compressed Jacobian (zero where not valid).
        index: `layout`'s indices.
        keep: (2 (nx + 1) (ny + 1),) 1 on the moving node components, 0 on the held ones.
        solved: (ny, nx) bool, the cells whose continuity is solved (None without pressures).
        dense_max, cycle_kind, sweeps: the multigrid cycles' settings (`jmpm.Multigrid`).
        displacement: the displacement cycle's coarsening, ``transfer="bilinear"`` (the default:
            `jmpm.solvers.multigrid.build_geometric`) or ``"aggregation"`` (`build_aggregation`, with
            the rigid-body modes), and its smoother (their smoother, scaling, degree, ratio, and
            aggregation's smoothed; their defaults if absent).
    """
    flat = jnp.concatenate([vals.ravel(), jnp.zeros((1,), vals.dtype)])
    keep = keep.reshape(ny + 1, nx + 1, 2)
    K = flat[index["uu"]]
    n_off = K.shape[0]
    reach = mg.reach_of(K)
    # held components out: K_ij keep_i keep_j, identity rows (and columns) on the held ones
    K = jnp.stack([K[o] * keep[..., :, None] * shifted(keep, dy, dx)[..., None, :]
                   for o, (dy, dx) in enumerate(mg.offsets(reach))])
    K = K.at[n_off // 2].add(jnp.eye(2, dtype=vals.dtype)[None, None] * (1 - keep)[..., None])
    transfer = displacement.pop("transfer", "bilinear")
    if transfer not in ("bilinear", "aggregation"):
        raise ValueError(f"build_saddle: transfer must be 'bilinear' or 'aggregation', got {transfer!r}")
    if transfer == "aggregation":
        hu = mg.build_aggregation(K, rigid_body_modes(nx, ny, keep, vals.dtype), dense_max, cycle_kind, sweeps,
                                  **displacement)
    else:
        hu = mg.build_geometric(K, keep, dense_max, cycle_kind, sweeps, **displacement)
    if "pp" not in index:
        return Saddle(u=hu, p=None, gup=None, keep=keep, nx=nx, ny=ny)
    diag = K[n_off // 2][..., [0, 1], [0, 1]]  # (ny + 1, nx + 1, 2)
    dinv = keep / jnp.where(diag != 0, diag, 1.0)
    gup, gpu = flat[index["up"]], flat[index["pu"]]
    st = [-flat[index["pp"][o]] for o in range(9)]
    for l_, (dj, di) in enumerate(LOCAL_NODES):  # the shared node: l_ of the row's cell, l2 of the column's
        w = gpu[l_] * dinv[dj:dj + ny, di:di + nx]
        for o, (dy, dx) in enumerate(mg.OFFSETS):
            lj, li = dj - dy, di - dx
            if (lj, li) in LOCAL_NODES:
                st[o] = st[o] + jnp.sum(w * shifted(gup[LOCAL_NODES.index((lj, li))], dy, dx), axis=-1)
    st = jnp.stack([jnp.where(solved & shifted(solved, dy, dx), s, 1.0 * (o == mg.CENTRE))
                    for o, (s, (dy, dx)) in enumerate(zip(st, mg.OFFSETS))])
    hp = dataclasses.replace(mg.build(st, solved, dense_max, cycle_kind, sweeps), looped=True)
    return Saddle(u=hu, p=hp, gup=gup, keep=keep, nx=nx, ny=ny)


def _up(gup, y_p, nx, ny):
    """Gup y_p: the cells' pressures onto their nodes' rows, (ny, nx) -> (ny + 1, nx + 1, 2)."""
    out = jnp.zeros((ny + 1, nx + 1, 2), y_p.dtype)
    for l_, (dj, di) in enumerate(LOCAL_NODES):
        out = out.at[dj:dj + ny, di:di + nx].add(gup[l_] * y_p[..., None])
    return out


def _up_transpose(gup, y_u, nx, ny):
    """Gup^T y_u: (ny + 1, nx + 1, 2) -> (ny, nx)."""
    return sum(jnp.sum(gup[l_] * y_u[dj:dj + ny, di:di + nx], axis=-1) for l_, (dj, di) in enumerate(LOCAL_NODES))


def _u_solve(P: Saddle, r_u):
    """K^-1 r_u by one cycle, the identity on the held components."""
    return P.keep * mg.block_cycle(P.u, P.keep * r_u) + (1 - P.keep) * r_u


def apply_saddle(P: Saddle, r, transpose: bool = False):
    """M^-1 r (or M^-T r) for the unknowns (du, p, ...) (module docstring; entries after du and p,
    e.g. a boundary's own unknowns, are passed through).  With the cycles taken as symmetric, the
    transpose is the block lower-triangular solve: y_u = K^-1 r_u, y_p = S^-1 (r_p - Gup^T y_u)."""
    nx, ny = P.nx, P.ny
    n2 = 2 * (nx + 1) * (ny + 1)
    r_u = r[:n2].reshape(ny + 1, nx + 1, 2)
    if P.p is None:
        return jnp.concatenate([_u_solve(P, r_u).reshape(-1), r[n2:]])
    nc = nx * ny
    r_p = r[n2:n2 + nc].reshape(ny, nx)
    if not transpose:
        y_p = -mg.cycle(P.p, r_p)
        y_u = _u_solve(P, r_u - _up(P.gup, y_p, nx, ny))
    else:
        y_u = _u_solve(P, r_u)
        y_p = -mg.cycle(P.p, r_p - _up_transpose(P.gup, y_u, nx, ny))
    return jnp.concatenate([y_u.reshape(-1), y_p.reshape(-1), r[n2 + nc:]])


__all__ = ["compressed_matvec", "compressed_rmatvec", "layout", "Saddle", "rigid_body_modes", "build_saddle",
           "apply_saddle"]
