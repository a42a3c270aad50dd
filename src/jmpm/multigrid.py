"""A geometric multigrid V-cycle for the pressure system, used as the CG preconditioner.

The Schur operator ``A = c G^T M^-1 G + S/dt - L`` of `jmpm.pressure` couples a cell with the
eight cells that share a node with it, so it is a 9-point stencil on the (ny, nx) cell layout.
We assemble that stencil each step (cheap: shifted products of G), build coarser levels by
Galerkin coarsening with 2 x 2 aggregation (piecewise-constant prolongation over the active cells),
which keeps a 9-point stencil on every level, and smooth with l1-Jacobi (diagonal
``sum_j |a_ij|``, convergent for any SPD matrix without a tuned damping).  One symmetric V-cycle
(one pre- and one post-smoothing sweep, a dense solve on the coarsest level) is a symmetric
positive definite preconditioner, as CG requires.

Inactive (empty) cells are identity rows on the fine level and are left out of the aggregates.
"""

from __future__ import annotations

import jax.numpy as jnp

from ._pytree import pytree, static

# stencil offsets (dy, dx), row-major over dy, dx in -1, 0, 1
OFFSETS = tuple((dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1))
CENTRE = 4
# local node k of a cell -> (dj, di) of the node relative to the cell's lower-left node
_LOCAL = ((0, 0), (0, 1), (1, 1), (1, 0))


def _shift2(q, dy, dx):
    """out[j, i] = q[j + dy, i + dx] (zero outside) for a (ny, nx, ...) array."""
    ny, nx = q.shape[:2]
    pad = [(max(-dy, 0), max(dy, 0)), (max(-dx, 0), max(dx, 0))] + [(0, 0)] * (q.ndim - 2)
    qp = jnp.pad(q, pad)
    j0, i0 = max(dy, 0), max(dx, 0)
    return qp[j0:j0 + ny, i0:i0 + nx]


def assemble_stencil(spec, system) -> jnp.ndarray:
    """The 9-point stencil of the pressure operator: (9, ny, nx), A[o][j, i] couples cell (j, i)
    with cell (j + dy_o, i + dx_o).  Equal to `PressureSystem.matvec` (tested)."""
    ny, nx = spec.ny, spec.nx
    G4 = system.G_E.reshape(ny, nx, 4, 2)
    minv = system.minv_I.reshape(ny + 1, nx + 1, 2)
    st = [jnp.zeros((ny, nx), G4.dtype) for _ in OFFSETS]
    for k, (dj, di) in enumerate(_LOCAL):
        Gm = G4[:, :, k, :] * minv[dj:dj + ny, di:di + nx, :]
        for o, (dy, dx) in enumerate(OFFSETS):
            lj, li = dj - dy, di - dx  # the same node in the neighbour's local coordinates
            if (lj, li) not in _LOCAL:
                continue
            kk = _LOCAL.index((lj, li))
            st[o] = st[o] + system.c * jnp.sum(Gm * _shift2(G4[:, :, kk, :], dy, dx), axis=-1)
    faces = system.faces
    st[CENTRE] = st[CENTRE] + system.storage_over_dt.reshape(ny, nx) + jnp.sum(faces.couple, axis=0) + faces.sink
    for face, o in zip(range(4), (3, 5, 1, 7)):  # left, right, bottom, top
        st[o] = st[o] - faces.couple[face]
    act = system.active_E.reshape(ny, nx)
    st = [jnp.where(act, s, 1.0 if o == CENTRE else 0.0) for o, s in enumerate(st)]
    return jnp.stack(st)


def stencil_apply(st, x):
    """y = A x for a (9, ny, nx) stencil and an (ny, nx) field."""
    y = jnp.zeros_like(x)
    for o, (dy, dx) in enumerate(OFFSETS):
        y = y + st[o] * _shift2(x, dy, dx)
    return y


def _pad_even(a, fill=0.0):
    ny, nx = a.shape[-2:]
    pad = [(0, 0)] * (a.ndim - 2) + [(0, ny % 2), (0, nx % 2)]
    return jnp.pad(a, pad, constant_values=fill)


def coarsen(st, active):
    """Galerkin coarse stencil P^T A P for 2 x 2 aggregation over the active cells."""
    st = _pad_even(st * active[None].astype(st.dtype))
    st = st * _pad_even(active.astype(st.dtype))[None]  # rows of inactive cells out
    ny, nx = st.shape[1:]
    # mask columns: the neighbour must be active (columns of P are zero on inactive cells)
    act = _pad_even(active.astype(st.dtype))
    cols = jnp.stack([_shift2(act, dy, dx) for dy, dx in OFFSETS])
    st = st * cols
    Ny, Nx = ny // 2, nx // 2
    coarse = [jnp.zeros((Ny, Nx), st.dtype) for _ in OFFSETS]
    for ay in (0, 1):
        for ax in (0, 1):
            block = st[:, ay::2, ax::2]  # (9, Ny, Nx): fine cells at position (ay, ax) of each aggregate
            for o, (dy, dx) in enumerate(OFFSETS):
                O = OFFSETS.index(((ay + dy) // 2, (ax + dx) // 2))
                coarse[O] = coarse[O] + block[o]
    c_active = (act.reshape(Ny, 2, Nx, 2).sum(axis=(1, 3))) > 0
    coarse = [jnp.where(c_active, s, 1.0 if o == CENTRE else 0.0) for o, s in enumerate(coarse)]
    return jnp.stack(coarse), c_active


def _restrict(r, active):
    r = _pad_even(r * active)
    Ny, Nx = r.shape[0] // 2, r.shape[1] // 2
    return r.reshape(Ny, 2, Nx, 2).sum(axis=(1, 3))


def _prolong(e, active):
    ny, nx = active.shape
    f = jnp.repeat(jnp.repeat(e, 2, axis=0), 2, axis=1)[:ny, :nx]
    return f * active


@pytree
class Hierarchy:
    """Stencils, active masks and l1-Jacobi diagonals of every level; the coarsest dense inverse."""

    stencils: tuple
    actives: tuple
    l1: tuple
    coarse_inv: jnp.ndarray
    n_levels: int = static()


def build(st, active, min_size: int = 4) -> Hierarchy:
    """Coarsen until the grid is at most `min_size` cells along each axis."""
    stencils, actives = [st], [active]
    while max(stencils[-1].shape[1:]) > min_size:
        s, a = coarsen(stencils[-1], actives[-1])
        stencils.append(s)
        actives.append(a)
    l1 = tuple(jnp.sum(jnp.abs(s), axis=0) for s in stencils)
    last = stencils[-1]
    ny, nx = last.shape[1:]
    eye = jnp.eye(ny * nx, dtype=last.dtype).reshape(ny * nx, ny, nx)
    dense = jnp.stack([stencil_apply(last, e).reshape(-1) for e in eye], axis=1)
    return Hierarchy(stencils=tuple(stencils), actives=tuple(actives), l1=l1, coarse_inv=jnp.linalg.inv(dense),
                     n_levels=len(stencils))


def v_cycle(h: Hierarchy, r, level: int = 0):
    """One symmetric V-cycle: an approximation of A^-1 r on `level` ((ny, nx) fields)."""
    if level == h.n_levels - 1:
        return (h.coarse_inv @ r.reshape(-1)).reshape(r.shape)
    st, act, d = h.stencils[level], h.actives[level], h.l1[level]
    actf = act.astype(r.dtype)
    x = r / d  # pre-smoothing from zero
    res = r - stencil_apply(st, x)
    ec = v_cycle(h, _restrict(res, actf), level + 1)
    x = x + _prolong(ec, actf)
    x = x + (r - stencil_apply(st, x)) / d  # post-smoothing
    return x


__all__ = ["assemble_stencil", "stencil_apply", "coarsen", "build", "v_cycle", "Hierarchy"]
