"""Geometric multigrid for the pressure system: the CG preconditioner that keeps iterations flat.

The Schur operator ``A = c G^T M^-1 G + S/dt - L`` of `jmpm.solvers.pressure` couples a cell with the
eight cells that share a node with it: a 9-point stencil on the (ny, nx) cell layout, assembled
once per step (`assemble_stencil`) and applied matrix-free (`stencil_apply`).

Why plain aggregation is not enough here.  With bilinear velocities and cell-constant pressures
(Q1-P0), the checkerboard pressure ``(-1)^(i+j)`` exerts no force on interior nodes: ``G`` maps it
to zero, so it lies in the near-null space of ``c G^T M^-1 G``, held up only by the small storage
and Darcy terms.  A point smoother cannot reduce it (A barely acts on it) and piecewise-constant
coarse cells cannot represent it: CG then needs 20-40 iterations on a 840-cell grid, more on finer
ones.  So the first coarsening is a two-vector aggregation: each 2 x 2 aggregate carries a
constant and a checkerboard coarse unknown (a degenerate aggregate, whose active cells all have one
checkerboard sign, keeps only the constant).  Coarser levels aggregate these 2-vectors 2 x 2 again
(block-constant).  Every coarse operator is the Galerkin product ``P^T A P``, which keeps a 9-point
block stencil on every level.  Smoothing is l1-Jacobi (diagonal ``sum_j |a_ij|``, convergent for
any SPD matrix with no tuned damping); the coarsest level (at most `dense_max` unknowns) is
solved exactly with a dense inverse, and a grid one cell wide (a column, tridiagonal) by a direct
tridiagonal solve.  One symmetric W-cycle (two coarse corrections per level) is a symmetric positive
definite preconditioner, as CG requires.

Stencils on a level are (9, ny, nx, d, d) blocks (d = 1 on the fine level, 2 below); fields are
(ny, nx, d).  Inactive (empty) cells are identity rows and are left out of every aggregate.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jmpm.kernels.fusion import materialise, parts, small_sum
from jmpm.kernels.grid import LOCAL_NODES, shifted
from jmpm.kernels.pytree import pytree, static


def offsets(reach: int = 1) -> tuple:
    """Stencil offsets (dy, dx), row-major over dy, dx in -reach ... reach: (2 reach + 1)^2 of them."""
    return tuple((dy, dx) for dy in range(-reach, reach + 1) for dx in range(-reach, reach + 1))


def reach_of(st) -> int:
    """The reach of a (n_offsets, ny, nx, ...) stencil (n_offsets = (2 reach + 1)^2)."""
    return (int(round(st.shape[0] ** 0.5)) - 1) // 2


# stencil offsets (dy, dx), row-major over dy, dx in -1, 0, 1
OFFSETS = offsets(1)
CENTRE = 4
FACE_OFFSETS = (3, 5, 1, 7)  # the offsets of the faces left, right, bottom, top (`jmpm.kernels.grid.WALLS`)
# The cycle's settings are arguments of `build` (from `jmpm.Multigrid`, part of the compile key):
# * cycle "W": two coarse corrections per level (the iterations stay flat as the grid is refined,
#   where a V-cycle's grow, at about the same cost per step);
# * sweeps 1: l1-Jacobi sweeps before and after each coarse correction (2 saves few iterations and
#   costs more per step and compile time on a CPU; benchmarks/scaling.py measures both);
# * dense_max 48: the coarsest level is solved by a dense inverse once it has at most this many unknowns.
# `build_aggregation`'s defaults for the displacement block of the implicit step (chosen by measurement on
# strip_footing, ``benchmarks/implicit_scaling.py --variants``; see `build_aggregation`)
SMOOTHER, SCALING, DEGREE, SMOOTHED, RATIO = "chebyshev", "block", 2, 0, 4.0


def assemble_stencil(spec, system) -> jnp.ndarray:
    """The 9-point stencil ``st`` of the pressure operator A, (9, ny, nx): with (dy_o, dx_o) =
    ``OFFSETS[o]``, ``st[o][j, i]`` is the entry of A in the row of cell (j, i) and the column of
    cell (j + dy_o, i + dx_o), so ``(A p)[j, i] = sum_o st[o][j, i] p[j + dy_o, i + dx_o]``
    (`stencil_apply`; j the row of cells from the bottom, i the column from the left).  Equal to
    `PressureSystem.matvec` (tested).

    The coupling c G^T M^-1 G is written out per shared node (4 local nodes x the offsets that
    share it: one fused kernel forward).  On a grid one cell wide (or high) the offsets across
    it are skipped: their terms are zero, and in reverse mode each term is a few kernels of its
    own.  It is assembled per node rather than from nine probe products (whole-field operations,
    several times the work forward and backward)."""
    ny, nx = spec.ny, spec.nx
    G4 = system.G_E.reshape(ny, nx, 4, 2)
    minv = system.minv_I.reshape(ny + 1, nx + 1, 2)
    st = [jnp.zeros((ny, nx), G4.dtype) for _ in OFFSETS]
    G_k = parts(G4, 2)  # one split: its transpose is one concatenation (`jmpm.kernels.fusion.parts`)
    for k, (dj, di) in enumerate(LOCAL_NODES):
        Gm = G_k[k] * minv[dj:dj + ny, di:di + nx, :]
        for o, (dy, dx) in enumerate(OFFSETS):
            lj, li = dj - dy, di - dx  # the same node in the neighbour's local coordinates
            if (lj, li) not in LOCAL_NODES or (dx and nx == 1) or (dy and ny == 1):
                continue
            kk = LOCAL_NODES.index((lj, li))
            Gn = shifted(G_k[kk], dy, dx)
            st[o] = st[o] + system.c * small_sum(Gm * Gn, -1)
    faces = system.faces
    st[CENTRE] = st[CENTRE] + system.storage_over_dt.reshape(ny, nx) + jnp.sum(faces.couple, axis=0) + faces.sink
    for face, o in enumerate(FACE_OFFSETS):
        st[o] = st[o] - faces.couple[face]
    act = system.active_E.reshape(ny, nx)
    st = [jnp.where(act, s, 1.0 if o == CENTRE else 0.0) for o, s in enumerate(st)]
    return jnp.stack(st)


def _shifts(x, reach: int = 1):
    """The neighbour views x[j + dy, i + dx] (zero outside) of an (ny, nx, ...) field, in
    `offsets(reach)` order (nine for the default reach 1), from one padded copy (a pad per offset
    would be a buffer per offset, each recomputing x when x is an expression)."""
    ny, nx = x.shape[:2]
    r = reach
    xp = jnp.pad(x, [(r, r), (r, r)] + [(0, 0)] * (x.ndim - 2))
    return [xp[r + dy:r + dy + ny, r + dx:r + dx + nx] for dy, dx in offsets(r)]


def stencil_apply(st, x):
    """y = A x for a scalar (9, ny, nx) stencil and an (ny, nx) field (on a grid one cell wide or
    high the offsets across it, zero, are left out)."""
    ny, nx = x.shape[:2]
    return sum(a * xs for o, (a, xs) in enumerate(zip(parts(st, 0), _shifts(x)))
               if not (OFFSETS[o][1] and nx == 1) and not (OFFSETS[o][0] and ny == 1))


def _matvec_small(a, x):
    """(..., d, d) @ (..., d) with the d-sum written out (elementwise, fusable)."""
    return sum(a[..., :, c] * x[..., c, None] for c in range(a.shape[-1]))


def block_apply(st, x):
    """y = A x for a block (n_offsets, ny, nx, d, d) stencil (`offsets(reach)` order; nine for a
    9-point stencil) and an (ny, nx, d) field."""
    return sum(_matvec_small(st[o], xs) for o, xs in enumerate(_shifts(x, reach_of(st))))


def block_apply_transpose(st, x):
    """y = A^T x for a block stencil (`block_apply`'s layout): each row's entries scattered back to
    their columns, (ny, nx, d) -> (ny, nx, d)."""
    ny, nx = x.shape[:2]
    r = reach_of(st)
    y = jnp.zeros((ny + 2 * r, nx + 2 * r) + x.shape[2:], x.dtype)
    for o, (dy, dx) in enumerate(offsets(r)):
        t = sum(st[o][..., f, :] * x[..., f, None] for f in range(st.shape[-2]))  # (ny, nx, d_col)
        y = y.at[r + dy:r + dy + ny, r + dx:r + dx + nx].add(t)
    return y[r:r + ny, r:r + nx]


def _pad_even(a):
    """Pad the leading two (ny, nx) axes with zeros to even sizes."""
    ny, nx = a.shape[:2]
    return jnp.pad(a, [(0, ny % 2), (0, nx % 2)] + [(0, 0)] * (a.ndim - 2))


def _aggregates(a):
    """(ny, nx, ...) -> (2, 2, Ny, Nx, ...): the four fine positions (ay, ax) of every 2 x 2 aggregate."""
    a = _pad_even(a)
    ny, nx = a.shape[:2]
    a = a.reshape((ny // 2, 2, nx // 2, 2) + a.shape[2:])
    return jnp.moveaxis(a, (1, 3), (0, 1))


def fine_basis(active, dtype=None):
    """Prolongation basis of the first coarsening, (ny, nx, 1, 2): constant and checkerboard.

    The checkerboard column is dropped (zero) in aggregates where it equals +-the constant (all
    active cells of one sign), and everywhere on grids one cell wide or high (no 2-D checkerboard
    mode there, and a 2-vector aggregate would not coarsen at all).
    """
    ny, nx = active.shape
    actf = active.astype(dtype or jnp.result_type(float))  # the stencil's dtype: float32 runs stay float32
    if nx == 1 or ny == 1:
        return actf[:, :, None, None]
    j, i = jnp.meshgrid(jnp.arange(ny), jnp.arange(nx), indexing="ij")
    chk = jnp.where((i + j) % 2 == 0, 1.0, -1.0).astype(actf.dtype) * actf
    count = _aggregates(actf).sum(axis=(0, 1))
    sign_sum = _aggregates(chk).sum(axis=(0, 1))
    keep = jnp.abs(sign_sum) < count  # both signs present: the two columns are independent
    keep_f = jnp.repeat(jnp.repeat(keep, 2, axis=0), 2, axis=1)[:ny, :nx].astype(actf.dtype)
    return jnp.stack([actf, chk * keep_f], axis=-1)[:, :, None, :]


def _block_basis(active, dtype):
    """Block-constant prolongation basis of a coarse level: (ny, nx, d, d) identity on active dofs."""
    d = active.shape[-1]
    return jnp.eye(d, dtype=dtype)[None, None] * active.astype(dtype)[..., None]


def coarsen(st, B):
    """Galerkin coarse block stencil P^T A P for 2 x 2 aggregation with the per-cell basis B.

    Args:
        st: (n_offsets, ny, nx, df, df) fine stencil of reach r (9 offsets: r = 1).  B: (ny, nx,
            df, dc) basis (zero on inactive cells or unknowns).

    Returns:
        (n_coarse, Ny, Nx, dc, dc) coarse stencil of reach (r + 1) // 2 (a 9-point stencil stays
        9-point; identity rows on coarse dofs without any fine support) and the (Ny, Nx, dc) bool
        mask of the supported coarse dofs.
    """
    Ba = _aggregates(B)
    Ny, Nx, dc = Ba.shape[2], Ba.shape[3], B.shape[-1]
    fine_offsets = offsets(reach_of(st))
    coarse_offsets = offsets((reach_of(st) + 1) // 2)
    coarse = [jnp.zeros((Ny, Nx, dc, dc), st.dtype) for _ in coarse_offsets]
    st_a = [_aggregates(jnp.moveaxis(st, 0, 2))[:, :, :, :, o] for o in range(len(fine_offsets))]  # (2, 2, Ny, Nx, df, df)
    for o, (dy, dx) in enumerate(fine_offsets):
        Bn = _aggregates(shifted(B, dy, dx))
        for ay in (0, 1):
            for ax in (0, 1):
                O = coarse_offsets.index(((ay + dy) // 2, (ax + dx) // 2))
                A_, Bs, Bt = st_a[o][ay, ax], Ba[ay, ax], Bn[ay, ax]  # (.., df, df), (.., df, dc), (.., df, dc)
                df = A_.shape[-1]
                AB = sum(A_[..., :, g, None] * Bt[..., g, None, :] for g in range(df))  # (.., df, dc)
                coarse[O] = coarse[O] + sum(Bs[..., f, :, None] * AB[..., f, None, :] for f in range(df))
    support = jnp.sum(Ba**2, axis=(0, 1, 4)) > 0  # (Ny, Nx, dc)
    eye = jnp.eye(dc, dtype=st.dtype)
    centre = len(coarse_offsets) // 2
    coarse[centre] = coarse[centre] + eye[None, None] * (~support).astype(st.dtype)[..., None]
    return jnp.stack(coarse), support


def _dense(st):
    """Dense matrix of a block stencil: (ny nx d, ny nx d)."""
    ny, nx, d = st.shape[1], st.shape[2], st.shape[3]
    n = ny * nx * d
    eye = jnp.eye(n, dtype=st.dtype).reshape(n, ny, nx, d)
    return jax.vmap(lambda e: block_apply(st, e).reshape(-1))(eye).T


@pytree
class Hierarchy:
    """Block stencils, prolongation bases and l1-Jacobi diagonals per level; the coarsest inverse."""

    stencils: tuple  # (9, ny, nx, d, d) per level
    bases: tuple  # (ny, nx, d_level, d_next) per level above the coarsest
    l1: tuple  # (ny, nx, d) per level above the coarsest
    coarse_inv: jnp.ndarray  # dense inverse of the coarsest level, or its (3, ny) tridiagonal bands
    n_levels: int = static()
    tridiagonal: bool = static()
    cycle_kind: str = static(default="W")
    sweeps: int = static(default=1)
    # the W-cycle's two coarse corrections as a loop (one copy of each level's code in the program, not
    # 2^level: compile time linear in the levels, at one stencil product more per correction)
    looped: bool = static(default=False)
    # `build_aggregation`'s smoothers (the pressure hierarchy of `build` keeps l1-Jacobi on `l1`):
    # per level above the coarsest the inverse of the smoother's diagonal D ((ny, nx, d) scalar l1, or
    # (ny, nx, d, d) node-block l1 inverses), lmax the estimate of the largest eigenvalue of D^-1 A,
    # omega the prolongator smoothing's damping (levels below `smoothed`: P = (I - omega D^-1 A) P_tent)
    dinv: tuple = ()
    lmax: tuple = ()
    omega: tuple = ()
    smoother: str = static(default="jacobi")  # "jacobi" (sweeps of D^-1) or "chebyshev" (degree `degree` in D^-1 A)
    degree: int = static(default=2)
    smoothed: int = static(default=0)  # the top levels whose prolongator is smoothed
    ratio: float = static(default=RATIO)  # lmax over the lower end of the Chebyshev interval
    # how a level's corrections reach the level above: "aggregation" (the per-aggregate bases of
    # `bases`) or "bilinear" (`build_geometric`: `bases` holds each level's mask of moving unknowns)
    transfer: str = static(default="aggregation")

    @property
    def exact(self) -> bool:
        """One level only: the cycle is the exact inverse (tridiagonal or dense)."""
        return self.n_levels == 1


def solves_directly(ny: int, nx: int, dense_max: int) -> bool:
    """Whether `build` makes a one-level hierarchy (`Hierarchy.exact`) for an (ny, nx) grid: a
    column one cell wide (tridiagonal) or at most `dense_max` cells (a dense inverse)."""
    return nx == 1 or ny * nx <= dense_max


def build(st, active, dense_max: int = 48, cycle_kind: str = "W", sweeps: int = 1) -> Hierarchy:
    """Coarsen the scalar (9, ny, nx) stencil until a level has at most `dense_max` unknowns;
    `cycle_kind` ("W" or "V") and `sweeps` (smoothing sweeps) set the cycle it will run.

    A grid one cell wide (a column) is tridiagonal: it is solved exactly on the fine level
    (`jax.lax.linalg.tridiagonal_solve`), with no coarsening at all."""
    if st.shape[2] == 1:
        bands = jnp.stack([st[1, :, 0], st[CENTRE, :, 0], st[7, :, 0]])  # below, centre, above
        return Hierarchy(stencils=(st[..., None, None],), bases=(), l1=(), coarse_inv=bands, n_levels=1,
                         tridiagonal=True, cycle_kind=cycle_kind, sweeps=sweeps)
    stencils, bases = [st[..., None, None]], []
    B = fine_basis(active, st.dtype)
    while stencils[-1].shape[1] * stencils[-1].shape[2] * stencils[-1].shape[3] > dense_max:
        s, support = coarsen(stencils[-1], B)
        bases.append(B)
        stencils.append(s)
        B = _block_basis(support, st.dtype)
    l1 = _l1_diagonals(stencils)
    return Hierarchy(stencils=tuple(stencils), bases=tuple(bases), l1=l1, coarse_inv=jnp.linalg.inv(_dense(stencils[-1])),
                     n_levels=len(stencils), tridiagonal=False, cycle_kind=cycle_kind, sweeps=sweeps)


def _l1_diagonals(stencils) -> tuple:
    """The l1-Jacobi diagonals sum_j |a_ij| (ny, nx, d) of every level above the coarsest."""
    return tuple(sum(jnp.abs(s[o, ..., c]) for o in range(s.shape[0]) for c in range(s.shape[-1])) for s in stencils[:-1])


def tentative_basis(Z, tol: float = 1e-8):
    """A prolongation basis from a near-null space, per 2 x 2 aggregate (smoothed aggregation's
    tentative prolongator): the aggregate's rows of Z orthonormalised (Gram-Schmidt, twice), a
    column that is (numerically) dependent on the earlier ones dropped (zero: an unsupported coarse
    unknown, `coarsen`), and the near-null space on the coarse level, Z = B Z_coarse.

    Args:
        Z: (ny, nx, d, m) the near-null vectors at each position (zero on held unknowns), e.g. the
            rigid-body modes of 2-D elasticity on the node components (m = 3).
        tol: a column whose norm falls below `tol` times its norm before the orthogonalisation is dropped.

    Returns:
        B (ny, nx, d, m) and Z_coarse (Ny, Nx, m, m) (its rows zero on dropped columns).
    """
    ny, nx, d, m = Z.shape
    Za = _aggregates(Z)  # (2, 2, Ny, Nx, d, m)
    Ny, Nx = Za.shape[2:4]
    V = jnp.moveaxis(Za, (0, 1), (2, 3)).reshape(Ny, Nx, 4 * d, m)  # each aggregate's (4 d, m) block
    Q, R = [], []
    for c in range(m):
        v = V[..., c]
        norm0 = jnp.sqrt(jnp.sum(v**2, axis=-1))
        coef = [jnp.zeros_like(norm0) for _ in range(m)]
        for _ in range(2):  # classical Gram-Schmidt, reorthogonalised
            for q_i, (q, _) in enumerate(Q):
                a = jnp.sum(q * v, axis=-1)
                coef[q_i] = coef[q_i] + a
                v = v - a[..., None] * q
        norm = jnp.sqrt(jnp.sum(v**2, axis=-1))
        ok = norm > tol * jnp.maximum(norm0, jnp.finfo(Z.dtype).tiny)
        q = jnp.where(ok[..., None], v / jnp.where(ok, norm, 1.0)[..., None], 0.0)
        coef[c] = jnp.where(ok, norm, 0.0)
        Q.append((q, ok))
        R.append(jnp.stack(coef, axis=-1))  # column c of R: (Ny, Nx, m)
    Qm = jnp.stack([q for q, _ in Q], axis=-1).reshape(Ny, Nx, 2, 2, d, m)
    B = jnp.moveaxis(Qm, (2, 3), (1, 3)).reshape(2 * Ny, 2 * Nx, d, m)[:ny, :nx]
    Rm = jnp.stack(R, axis=-1)  # (Ny, Nx, m (row), m (column))
    return B, Rm


def build_aggregation(st, Z, dense_max: int = 48, cycle_kind: str = "W", sweeps: int = 1, smoother: str = SMOOTHER,
                      scaling: str = SCALING, degree: int = DEGREE, smoothed: int = SMOOTHED,
                      ratio: float = RATIO) -> Hierarchy:
    """A multigrid hierarchy for a block (n_offsets, ny, nx, d, d) stencil of any reach by 2 x 2
    aggregation with a near-null space Z (ny, nx, d, m) (`tentative_basis`; the coarse levels carry
    m unknowns per aggregate and Z's coarse representation) and Galerkin coarse operators until a
    level has at most `dense_max` unknowns (solved by a dense inverse).

    Args:
        st, Z: the fine stencil and the near-null space (zero on held unknowns, whose rows and
            columns are the identity).
        dense_max: unknowns of the coarsest level.
        cycle_kind, sweeps: "W" or "V"; the smoothing steps before and after each coarse correction.
        smoother: "jacobi" (`sweeps` sweeps x <- x + D^-1 (r - A x)) or "chebyshev" (`sweeps` times the
            Chebyshev polynomial of `degree` in D^-1 A on [lmax / ratio, lmax], `chebyshev`).
        scaling: D: "l1" (the scalar diagonal sum_j |a_ij|) or "block" (the node blocks A_ii plus the
            off-block row sums |a_ij| on their diagonal, inverted per node, `block_l1_inverse`): both
            bound the spectrum of D^-1 A by 1, so neither needs a tuned damping.
        smoothed: the top levels whose prolongator is smoothed, P = (I - omega D^-1 A) P_tent with
            omega = 4 / (3 lmax) (smoothed aggregation; the coarse operator P^T A P is then probed,
            `galerkin_probed`); 0: the tentative prolongator everywhere (`coarsen`).
        ratio: lmax over the lower end of the Chebyshev interval.
    """
    _check_smoother(smoother, scaling)
    if degree < 1 or smoothed < 0 or ratio <= 1:
        raise ValueError(f"build_aggregation: degree >= 1, smoothed >= 0 and ratio > 1 expected, got {degree}, "
                         f"{smoothed}, {ratio}")
    stencils, bases, dinv, lmax, omega = [st], [], [], [], []
    while stencils[-1].shape[1] * stencils[-1].shape[2] * stencils[-1].shape[3] > dense_max and \
            stencils[-1].shape[1] * stencils[-1].shape[2] > 1:
        a = stencils[-1]
        d_a, l_a = _smoother_scaling(a, scaling)
        dinv.append(d_a)
        lmax.append(l_a)
        B, Zc = tentative_basis(Z)
        if len(stencils) <= smoothed:
            omega.append(4.0 / (3.0 * lmax[-1]))
            s = galerkin_probed(a, B, dinv[-1], omega[-1])
        else:
            omega.append(jnp.zeros((), st.dtype))
            s, _ = coarsen(a, B)
        Z = Zc
        bases.append(B)
        stencils.append(s)
    return Hierarchy(stencils=tuple(stencils), bases=tuple(bases), l1=_l1_diagonals(stencils),
                     coarse_inv=jnp.linalg.inv(_dense(stencils[-1])), n_levels=len(stencils), tridiagonal=False,
                     cycle_kind=cycle_kind, sweeps=sweeps, looped=True, dinv=tuple(dinv), lmax=tuple(lmax),
                     omega=tuple(omega), smoother=smoother, degree=degree, smoothed=min(smoothed, len(bases)),
                     ratio=float(ratio))


def _check_smoother(smoother: str, scaling: str) -> None:
    _check_choice("smoother", smoother, ("jacobi", "chebyshev"))
    _check_choice("scaling", scaling, ("l1", "block"))


def _smoother_scaling(a, scaling: str):
    """A level's smoother diagonal D^-1 (`build_aggregation`'s `scaling`) and the estimate of the
    largest eigenvalue of D^-1 A (`spectral_radius`)."""
    dinv = block_l1_inverse(a) if scaling == "block" else 1.0 / _l1_diagonals([a, None])[0]
    return dinv, spectral_radius(a, dinv)


def _check_choice(name, value, allowed):
    if value not in allowed:
        raise ValueError(f"build_aggregation: {name} must be one of {allowed}, got {value!r}")


def block_l1_inverse(st):
    """The inverses (ny, nx, d, d) of the node-block l1 diagonal of a block stencil: per node its
    block A_ii plus, on its diagonal, the sums |a_kj| of row k over the other nodes' columns.  D - A
    is then positive semidefinite for a symmetric positive semidefinite A (each off-block pair
    [[|a|, a], [a, |a|]] is), so D^-1 A has its spectrum in [0, 1]."""
    d = st.shape[-1]
    return jnp.linalg.inv(st[st.shape[0] // 2] + _off_block_row_sums(st)[..., None] * jnp.eye(d, dtype=st.dtype)[None, None])


def _off_block_row_sums(st):
    """(ny, nx, d) each row's sum of |a_kj| over the other nodes' columns (every offset but the centre)."""
    centre = st.shape[0] // 2
    return sum(jnp.sum(jnp.abs(st[o]), axis=-1) for o in range(st.shape[0]) if o != centre)


def _dscale(dinv, r):
    """D^-1 r for a scalar (ny, nx, d) or block (ny, nx, d, d) inverse diagonal."""
    return _matvec_small(dinv, r) if dinv.ndim == r.ndim + 1 else dinv * r


def _dscale_transpose(dinv, r):
    """D^-T r (`_dscale`)."""
    return _matvec_small(jnp.swapaxes(dinv, -1, -2), r) if dinv.ndim == r.ndim + 1 else dinv * r


def _coupled(st):
    """(ny, nx, d) 1 on the unknowns whose rows are not identity rows (held or unsupported unknowns
    are decoupled identity rows: their eigenvalue 1 of D^-1 A is no smoothing work)."""
    centre = st.shape[0] // 2
    d = st.shape[-1]
    own = jnp.sum(jnp.abs(st[centre] - jnp.eye(d, dtype=st.dtype)[None, None]), axis=-1)
    return ((_off_block_row_sums(st) + own) > 0).astype(st.dtype)


def spectral_radius(st, dinv, iterations: int = 15, safety: float = 1.1):
    """An upper estimate of the largest eigenvalue of D^-1 A on the coupled unknowns: `iterations`
    power iterations from a fixed start, times `safety`, at most 1 (the l1 bound of both scalings)."""
    mask = _coupled(st)
    ny, nx, d = st.shape[1:4]
    v = mask * jnp.cos(0.7 * jnp.arange(ny * nx * d, dtype=st.dtype)).reshape(ny, nx, d) + mask

    def power(_, v):
        w = mask * _dscale(dinv, block_apply(st, v))
        return w / jnp.maximum(jnp.linalg.norm(w), jnp.finfo(st.dtype).tiny)

    v = jax.lax.fori_loop(0, iterations, power, v / jnp.linalg.norm(v))
    est = jnp.linalg.norm(mask * _dscale(dinv, block_apply(st, v)))
    return jnp.minimum(safety * est, 1.0)


def chebyshev(apply_a, apply_dinv, b, x, lmin, lmax, degree: int):
    """`degree` steps of the Chebyshev iteration for A x = b preconditioned by D^-1 on the interval
    [lmin, lmax] of D^-1 A (Saad, Iterative Methods, Alg. 12.1): the error is multiplied by
    p(D^-1 A), p(t) = T_degree((theta - t) / delta) / T_degree(theta / delta), theta and delta the
    interval's centre and half-width, |p| <= 1 / T_degree(theta / delta) on the interval.
    x None: from zero (one product fewer)."""
    theta, delta = 0.5 * (lmax + lmin), 0.5 * (lmax - lmin)
    sigma = theta / delta
    rho = 1.0 / sigma
    d = apply_dinv(b if x is None else b - apply_a(x)) / theta
    x = d if x is None else x + d
    for _ in range(degree - 1):
        rho_new = 1.0 / (2.0 * sigma - rho)
        d = rho_new * rho * d + (2.0 * rho_new / delta) * apply_dinv(b - apply_a(x))
        x = x + d
        rho = rho_new
    return x


def _smoothed_prolong(st, B, dinv, omega, e):
    """P e = (I - omega D^-1 A) P_tent e."""
    t = _prolong(B, e)
    return t - omega * _dscale(dinv, block_apply(st, t))


def _smoothed_restrict(st, B, dinv, omega, r):
    """P^T r = P_tent^T (r - omega A^T D^-T r)."""
    return _restrict(B, r - omega * block_apply_transpose(st, _dscale_transpose(dinv, r)))


def galerkin_probed(st, B, dinv, omega):
    """The coarse block stencil P^T A P of the smoothed prolongator (`_smoothed_prolong`), of reach
    (3 r + 1) // 2 for a fine stencil of reach r, by probing (`_probed_stencil`); identity rows on
    coarse unknowns without fine support."""
    R = (3 * reach_of(st) + 1) // 2
    Ba = _aggregates(B)
    Ny, Nx, dc = Ba.shape[2], Ba.shape[3], B.shape[-1]

    def galerkin(e):
        return _smoothed_restrict(st, B, dinv, omega, block_apply(st, _smoothed_prolong(st, B, dinv, omega, e)))

    support = (jnp.sum(Ba**2, axis=(0, 1, 4)) > 0).astype(st.dtype)
    return _probed_stencil(galerkin, (Ny, Nx, dc), R, support, st.dtype)


def _probed_stencil(galerkin, shape, R: int, support, dtype):
    """The block stencil of reach R of the linear map `galerkin` on (Ny, Nx, dc) fields, by probing:
    the unknowns coloured with period 2 R + 1 per axis (no two of one colour within a row's reach R),
    one product per colour and component; identity rows where `support` (Ny, Nx, dc) is 0."""
    Ny, Nx, dc = shape
    p = 2 * R + 1
    J, I = np.meshgrid(np.arange(Ny), np.arange(Nx), indexing="ij")
    probes = np.zeros((p, p, dc, Ny, Nx, dc))
    for cy in range(p):
        for cx in range(p):
            for m in range(dc):
                probes[cy, cx, m, :, :, m] = (J % p == cy) & (I % p == cx)
    probes = jnp.asarray(probes.reshape(p * p * dc, Ny, Nx, dc), dtype)
    Y = jax.vmap(galerkin)(probes).reshape(p, p, dc, Ny, Nx, dc)  # Y[colour, column comp, J, I, row comp]
    coarse = []
    for dy, dx in offsets(R):
        inside = ((J + dy >= 0) & (J + dy < Ny) & (I + dx >= 0) & (I + dx < Nx)).astype(float)
        y = Y[(J + dy) % p, (I + dx) % p, :, J, I, :]  # (Ny, Nx, column comp, row comp)
        coarse.append(jnp.swapaxes(y, -1, -2) * jnp.asarray(inside, dtype)[..., None, None])
    coarse[len(coarse) // 2] = coarse[len(coarse) // 2] + jnp.eye(dc, dtype=dtype)[None, None] * (1 - support)[..., None]
    return jnp.stack(coarse)


# ----------------------------------------------------------------------------------------------
# Geometric (vertex-centred) coarsening of node fields, for the implicit step's displacement block
# ----------------------------------------------------------------------------------------------


def _coarse_count(n: int) -> int:
    """Nodes of the coarse level of an axis of n nodes: every other node, the last one kept (n <= 2: no
    coarsening)."""
    return n if n <= 2 else n // 2 + 1


def _interpolate_axis(e, n: int, axis: int):
    """Linear interpolation along `axis` from the coarse nodes (the even fine nodes) to n fine nodes."""
    N = e.shape[axis]
    if N == n:
        return e
    lo = jax.lax.slice_in_dim(e, 0, N - 1, axis=axis)
    mid = 0.5 * (lo + jax.lax.slice_in_dim(e, 1, N, axis=axis))
    pairs = jnp.stack([lo, mid], axis=axis + 1)
    shape = list(e.shape)
    shape[axis] = 2 * (N - 1)
    fine = jnp.concatenate([pairs.reshape(shape), jax.lax.slice_in_dim(e, N - 1, N, axis=axis)], axis=axis)
    return jax.lax.slice_in_dim(fine, 0, n, axis=axis)


def _restrict_axis(r, N: int, axis: int):
    """The transpose of `_interpolate_axis`: n fine nodes -> N coarse ones."""
    n = r.shape[axis]
    if N == n:
        return r
    pad = [(0, 0)] * r.ndim
    pad[axis] = (0, 2 * N - 1 - n)
    r = jnp.pad(r, pad)
    even = jax.lax.slice_in_dim(r, 0, 2 * N - 1, stride=2, axis=axis)
    odd = jax.lax.slice_in_dim(r, 1, 2 * N - 2, stride=2, axis=axis)
    left, right = [(0, 0)] * r.ndim, [(0, 0)] * r.ndim
    left[axis], right[axis] = (1, 0), (0, 1)
    return even + 0.5 * (jnp.pad(odd, left) + jnp.pad(odd, right))


def _bilinear_prolong(mask, e):
    """P e: bilinear interpolation of a coarse (Ny, Nx, d) node field to the fine nodes of `mask`
    (ny, nx, d), zero on the fine unknowns the mask holds (0)."""
    ny, nx = mask.shape[:2]
    return mask * _interpolate_axis(_interpolate_axis(e, ny, 0), nx, 1)


def _bilinear_restrict(mask, r, shape):
    """P^T r (`_bilinear_prolong`) onto the coarse (Ny, Nx) nodes of `shape`."""
    return _restrict_axis(_restrict_axis(mask * r, shape[0], 0), shape[1], 1)


def build_geometric(st, keep, dense_max: int = 48, cycle_kind: str = "W", sweeps: int = 1, smoother: str = SMOOTHER,
                    scaling: str = SCALING, degree: int = DEGREE, ratio: float = RATIO) -> Hierarchy:
    """A multigrid hierarchy for a block (n_offsets, ny, nx, d, d) stencil of any reach on a grid's
    nodes by geometric coarsening: every other node per axis (vertex-centred), bilinear prolongation
    of each component, Galerkin coarse operators P^T A P (probed, `_probed_stencil`: a fine reach r
    gives (r + 2) // 2, so reach 2 stays 2), until a level has at most `dense_max` unknowns (or
    neither axis coarsens further), solved by a dense inverse.  Unlike aggregation with piecewise
    rigid-body modes, bilinear interpolation reproduces the smooth displacement fields of elasticity
    at every scale, which keeps the iterations flat as the grid is refined.

    Args:
        st: the fine stencil (identity rows and columns on held unknowns).
        keep: (ny, nx, d) 1 on the moving unknowns, 0 on the held ones (left out of every coarse space).
        dense_max, cycle_kind, sweeps, smoother, scaling, degree, ratio: as `build_aggregation`.
    """
    _check_smoother(smoother, scaling)
    stencils, masks, dinv, lmax = [st], [], [], []
    mask = keep.astype(st.dtype)
    while True:
        a = stencils[-1]
        ny, nx, d = a.shape[1:4]
        Ny, Nx = _coarse_count(ny), _coarse_count(nx)
        if ny * nx * d <= dense_max or (Ny, Nx) == (ny, nx):
            break
        d_a, l_a = _smoother_scaling(a, scaling)
        dinv.append(d_a)
        lmax.append(l_a)
        support = (_bilinear_restrict(mask, mask, (Ny, Nx)) > 0).astype(st.dtype)

        def galerkin(e, a=a, mask=mask, shape=(Ny, Nx)):
            return _bilinear_restrict(mask, block_apply(a, _bilinear_prolong(mask, e)), shape)

        masks.append(mask)
        stencils.append(_probed_stencil(galerkin, (Ny, Nx, d), (reach_of(a) + 2) // 2, support, st.dtype))
        mask = support
    return Hierarchy(stencils=tuple(stencils), bases=tuple(masks), l1=_l1_diagonals(stencils),
                     coarse_inv=jnp.linalg.inv(_dense(stencils[-1])), n_levels=len(stencils), tridiagonal=False,
                     cycle_kind=cycle_kind, sweeps=sweeps, looped=True, dinv=tuple(dinv), lmax=tuple(lmax),
                     smoother=smoother, degree=degree, ratio=float(ratio), transfer="bilinear")


def block_cycle(h: Hierarchy, r):
    """One multigrid cycle on an (ny, nx, d) block field (`build_aggregation`'s hierarchy): an
    approximation of A^-1 r, linear in r."""
    return _cycle(h, r, 0)


def _restrict(B, r):
    """Coarse residual sum_{aggregate} B^T r: (ny, nx, df) -> (Ny, Nx, dc)."""
    rc = _aggregates(sum(B[..., f, :] * r[..., f, None] for f in range(B.shape[-2])))
    return rc[0, 0] + rc[0, 1] + rc[1, 0] + rc[1, 1]


def _prolong(B, e):
    """Fine correction B e_coarse: (Ny, Nx, dc) -> (ny, nx, df)."""
    ny, nx = B.shape[:2]
    ef = jnp.repeat(jnp.repeat(e, 2, axis=0), 2, axis=1)[:ny, :nx]
    return sum(B[..., :, c] * ef[:, :, c, None] for c in range(B.shape[-1]))


def _coarse_correction(h: Hierarchy, rc, lv: int, token):
    """Approximate A_lv^-1 rc: one cycle, or two (a W-cycle) where the level is not the coarsest."""
    if h.looped and h.cycle_kind == "W" and lv < h.n_levels - 1:
        return jax.lax.fori_loop(0, 2, lambda _, e: e + _cycle(h, rc - block_apply(h.stencils[lv], e), lv, token),
                                 jnp.zeros_like(rc))
    e = _cycle(h, rc, lv, token)
    if h.cycle_kind == "W" and lv < h.n_levels - 1:
        e = e + _cycle(h, rc - block_apply(h.stencils[lv], _kept(e, token)), lv, token)
    return e


def _kept(x, token):
    """x computed into memory before a stencil reads it nine times (`jmpm.kernels.fusion.materialise`;
    without a token, as it is)."""
    return x if token is None else materialise(x, token)


def _cycle(h: Hierarchy, r, lv: int, token=None):
    if h.tridiagonal:
        lower, diag, upper = h.coarse_inv  # the couplings out of the grid are zero by construction
        return jax.lax.linalg.tridiagonal_solve(lower, diag, upper, r.reshape(-1, 1)).reshape(r.shape)
    if lv == h.n_levels - 1:
        return (h.coarse_inv @ r.reshape(-1)).reshape(r.shape)
    if h.smoother == "chebyshev" or h.smoothed or h.transfer == "bilinear" or (h.dinv and h.dinv[lv].ndim == 4):
        return _smoothed_cycle(h, r, lv, token)
    st, B, d = h.stencils[lv], h.bases[lv], h.l1[lv]
    r = _kept(r, token)
    x = r / d  # pre-smoothing from zero
    for _ in range(h.sweeps - 1):
        x = _kept(x, token)
        x = x + (r - block_apply(st, x)) / d
    x = _kept(x, token)
    x = x + _prolong(B, _coarse_correction(h, _restrict(B, r - block_apply(st, x)), lv + 1, token))
    for _ in range(h.sweeps):
        x = _kept(x, token)
        x = x + (r - block_apply(st, x)) / d  # post-smoothing
    return x


def _smooth(h: Hierarchy, lv: int, r, x):
    """The smoother of level lv on A x = r from x (None: zero): `h.sweeps` Jacobi sweeps or Chebyshev
    polynomials with the level's D^-1."""
    st, dinv = h.stencils[lv], h.dinv[lv]
    lmax = h.lmax[lv]
    for _ in range(h.sweeps):
        if h.smoother == "chebyshev":
            x = chebyshev(lambda v: block_apply(st, v), lambda v: _dscale(dinv, v), r, x, lmax / h.ratio, lmax, h.degree)
        else:
            x = _dscale(dinv, r if x is None else r - block_apply(st, x)) + (0.0 if x is None else x)
    return x


def _smoothed_cycle(h: Hierarchy, r, lv: int, token):
    """`_cycle` with `build_aggregation`'s smoothers and (on the top `h.smoothed` levels) smoothed
    prolongators."""
    st, B = h.stencils[lv], h.bases[lv]
    r = _kept(r, token)
    x = _kept(_smooth(h, lv, r, None), token)
    res = r - block_apply(st, x)
    if h.transfer == "bilinear":
        shape = h.stencils[lv + 1].shape[1:3]
        x = x + _bilinear_prolong(B, _coarse_correction(h, _bilinear_restrict(B, res, shape), lv + 1, token))
    elif lv < h.smoothed:
        dinv, omega = h.dinv[lv], h.omega[lv]
        rc = _smoothed_restrict(st, B, dinv, omega, res)
        x = x + _smoothed_prolong(st, B, dinv, omega, _coarse_correction(h, rc, lv + 1, token))
    else:
        x = x + _prolong(B, _coarse_correction(h, _restrict(B, res), lv + 1, token))
    return _smooth(h, lv, r, _kept(x, token))


def cycle(h: Hierarchy, r, token=None):
    """One symmetric multigrid cycle (`h.cycle_kind`): an approximation of A^-1 r for an (ny, nx) fine-level field.

    token: a traced int32 scalar the compiler cannot know (e.g. CG's iteration counter): each
    level's iterate is then computed into memory once before a stencil reads it (`jmpm.kernels.fusion`),
    instead of being recomputed for each of the nine neighbours it is read as, and so is the result
    (its consumers, CG's dot and new direction, would each recompute the prolongation chain)."""
    return _kept(_cycle(h, r[..., None], 0, token)[..., 0], token)


__all__ = ["solves_directly", "assemble_stencil", "stencil_apply", "block_apply", "block_apply_transpose", "fine_basis",
           "coarsen", "build", "cycle", "Hierarchy", "offsets", "reach_of", "tentative_basis", "build_aggregation",
           "block_cycle", "block_l1_inverse", "spectral_radius", "chebyshev", "galerkin_probed", "build_geometric"]
