import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jmpm.kernels.grid import GridSpec, locate
from jmpm.solvers.pressure import (
    PressureSystem,
    apply_G,
    apply_GT,
    apply_laplacian,
    cell_sum,
    gradient_operator,
    sample_cell_field,
    solve_pressure,
    transmissibilities,
)

SPEC = GridSpec(nx=5, ny=4, h=0.5, x0=0.0, y0=0.0)
DRAINED = (False, True, False, True)


def _system(rng, empty=(3, 4, 9)):
    """Random particles in all cells but `empty`, random masses, some fixed dofs."""
    centres = SPEC.cell_centres()
    keep = np.setdiff1d(np.arange(SPEC.n_cells), empty)
    x = np.concatenate([centres[keep] + rng.uniform(-0.24, 0.24, (len(keep), 2)) for _ in range(4)])
    vol = jnp.asarray(rng.uniform(0.03, 0.07, len(x)))
    cell, N, dN, _ = locate(SPEC, jnp.asarray(x))
    cn = jnp.asarray(SPEC.cell_nodes())
    G_E = gradient_operator(SPEC, cell, vol, dN)
    V_E = cell_sum(SPEC, cell, vol)
    active = V_E > 0
    minv = jnp.asarray(rng.uniform(0.5, 2.0, (SPEC.n_nodes, 2)) * (rng.uniform(size=(SPEC.n_nodes, 2)) > 0.2))
    faces = transmissibilities(SPEC, active, DRAINED, jnp.asarray(5.6e-6))
    sys_ = PressureSystem(G_E=G_E, minv_I=minv, storage_over_dt=0.4 * V_E / (2.2e6 * 0.01), faces=faces,
                          active_E=active, c=jnp.asarray(0.006))
    return sys_, active, cn


def _dense(sys_):
    return np.asarray(jax.vmap(lambda e: sys_.matvec(SPEC, e))(jnp.eye(SPEC.n_cells))).T


def test_GT_is_the_adjoint_of_G(rng):
    sys_, _, cn = _system(rng)
    p = jnp.asarray(rng.normal(size=SPEC.n_cells))
    v = jnp.asarray(rng.normal(size=(SPEC.n_nodes, 2)))
    lhs = jnp.vdot(apply_G(SPEC, sys_.G_E, p), v)
    rhs = jnp.vdot(p, apply_GT(SPEC, sys_.G_E, v))
    np.testing.assert_allclose(lhs, rhs, rtol=1e-12)


def test_divergence_of_a_linear_velocity_field_is_exact(rng):
    sys_, active, cn = _system(rng)
    xy = jnp.asarray(SPEC.node_xy())
    v = jnp.stack([0.3 * xy[:, 0] - 0.1 * xy[:, 1], 0.2 * xy[:, 0] + 0.7 * xy[:, 1]], axis=1)
    div = apply_GT(SPEC, sys_.G_E, v)
    # (G^T v)_E = V_E div v for a linear field, div v = 0.3 + 0.7
    vol_E = np.asarray(sys_.storage_over_dt) * 2.2e6 * 0.01 / 0.4
    np.testing.assert_allclose(np.asarray(div), 1.0 * vol_E, rtol=1e-12, atol=1e-14)


def test_cell_laplacian_is_exact_for_a_quadratic_field():
    active = jnp.ones(SPEC.n_cells, bool)
    T = 5.6e-6
    faces = transmissibilities(SPEC, active, DRAINED, jnp.asarray(T))
    c = SPEC.cell_centres()
    a, b, cxy, d, e = 0.7, -1.3, 0.4, 2.0, -0.5
    p = a * c[:, 0] ** 2 + b * c[:, 1] ** 2 + cxy * c[:, 0] * c[:, 1] + d * c[:, 0] + e * c[:, 1] + 3.0
    Lp = np.asarray(apply_laplacian(SPEC, faces, jnp.asarray(p))).reshape(SPEC.ny, SPEC.nx)
    expected = T * (2 * a + 2 * b) * SPEC.h**2  # flux balance = integral of T lap p over the cell
    np.testing.assert_allclose(Lp[1:-1, 1:-1], expected, rtol=1e-10)


def test_drained_face_sits_half_a_cell_away():
    # one column of cells, drained on top: a linear p vanishing at the top face is reproduced
    spec = GridSpec(nx=1, ny=6, h=0.5, x0=0.0, y0=0.0)
    faces = transmissibilities(spec, jnp.ones(6, bool), (False, False, False, True), jnp.asarray(1.0))
    y = spec.cell_centres()[:, 1]
    p = 3.0 - y  # zero at the top face y = 3, slope -1
    Lp = np.asarray(apply_laplacian(spec, faces, jnp.asarray(p)))
    np.testing.assert_allclose(Lp[1:], 0.0, atol=1e-12)  # interior and top cell: no net flux
    # bottom cell: impermeable below, so only the face above: T (p_1 - p_0) = T * slope * h
    np.testing.assert_allclose(Lp[0], 1.0 * (-1.0) * spec.h, rtol=1e-12)


def test_an_open_wall_drains_at_the_material_surface_and_a_closed_one_not():
    # one row of cells; the last cell holds material in its left fifth (centroid at 0.1 h): with the
    # right wall open (free, untouched at the start) its face to the wall is a free surface 0.1 h
    # from the centroid, as to an empty cell; impermeable, no flow; drained, at the wall (0.9 h)
    spec = GridSpec(nx=3, ny=1, h=0.5, x0=0.0, y0=0.0)
    active, offset = jnp.ones(3, bool), jnp.asarray([[0.5, 0.5], [0.5, 0.5], [0.1, 0.5]])
    sink = {}
    for name, drained, open_walls in (("open", (False,) * 4, (False, True, False, False)),
                                      ("closed", (False,) * 4, (False,) * 4),
                                      ("drained", (False, True, False, False), (False,) * 4)):
        sink[name] = np.asarray(transmissibilities(spec, active, drained, jnp.asarray(2.0), offset,
                                                   open_walls=open_walls).sink).ravel()
    np.testing.assert_allclose(sink["open"], [0.0, 0.0, 2.0 / 0.1], rtol=1e-12)
    np.testing.assert_allclose(sink["closed"], 0.0, atol=0.0)
    np.testing.assert_allclose(sink["drained"], [0.0, 0.0, 2.0 / 0.9], rtol=1e-12)


def test_a_drained_top_wall_over_a_settled_column_is_its_surface(rng):
    """A column whose top cells settled to 60% full (centroids at 0.3 h) under a drained top grid wall
    drains as the same column with an empty row above it and the wall closed: the drained condition
    is at the material's surface, however many empty rows the grid has above it; a full top row
    drains over h/2 to the wall either way."""
    short, tall = GridSpec(nx=2, ny=2, h=0.5, x0=0.0, y0=0.0), GridSpec(nx=2, ny=3, h=0.5, x0=0.0, y0=0.0)
    offset = np.full((6, 2), 0.5)
    offset[2:4, 1] = 0.3
    k = rng.uniform(0.5, 2.0, 6)
    active = np.ones(6, bool)
    active[4:] = False
    top = (False, False, False, True)
    t_short = transmissibilities(short, jnp.ones(4, bool), top, jnp.asarray(k[:4]), jnp.asarray(offset[:4]))
    t_tall = transmissibilities(tall, jnp.asarray(active), (False,) * 4, jnp.asarray(k), jnp.asarray(offset))
    np.testing.assert_allclose(np.asarray(t_short.sink), np.asarray(t_tall.sink).reshape(3, 2)[:2], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(t_short.sink).reshape(2, 2)[1], k[2:4] / 0.3, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(t_short.couple), np.asarray(t_tall.couple)[:, :2], rtol=1e-12)
    full = transmissibilities(short, jnp.ones(4, bool), top, jnp.asarray(k[:4]), jnp.full((4, 2), 0.5)).sink
    np.testing.assert_allclose(np.asarray(full).reshape(2, 2)[1], k[2:4] / 0.5, rtol=1e-12)


def test_pressure_operator_is_symmetric_positive_definite(rng):
    sys_, active, _ = _system(rng)
    A = _dense(sys_)
    np.testing.assert_allclose(A, A.T, rtol=1e-12, atol=1e-12 * np.abs(A).max())
    eig = np.linalg.eigvalsh(0.5 * (A + A.T))
    assert eig.min() > 0
    from jmpm.solvers import multigrid as mg

    centre = np.asarray(mg.assemble_stencil(SPEC, sys_)[mg.CENTRE]).reshape(-1)
    np.testing.assert_allclose(centre, np.diag(A), rtol=1e-12)  # the Jacobi preconditioner
    # empty cells are outside the system: identity rows
    inactive = ~np.asarray(active)
    np.testing.assert_allclose(A[inactive][:, inactive], np.eye(inactive.sum()))
    assert np.all(A[inactive][:, ~inactive] == 0)


def test_cg_solve_matches_a_dense_solve(rng):
    sys_, active, _ = _system(rng)
    A = _dense(sys_)
    b = jnp.where(active, jnp.asarray(rng.normal(size=SPEC.n_cells)), 0.0)
    guess = jnp.where(active, jnp.asarray(rng.normal(size=SPEC.n_cells)), 0.0)
    p, rel, ok, its = solve_pressure(SPEC, sys_, b, guess, tol=1e-10, maxiter=200, preconditioner="jacobi")
    assert bool(ok) and float(rel) < 1e-8
    np.testing.assert_allclose(np.asarray(p), np.linalg.solve(A, np.asarray(b)), rtol=1e-7, atol=1e-9)
    assert 1 < int(its) <= 200
    _, _, ok1, its1 = solve_pressure(SPEC, sys_, b, guess, tol=1e-10, maxiter=1, preconditioner="jacobi")
    assert not bool(ok1) and int(its1) == 1  # a truncated solve is reported


def test_sampling_reads_cell_values_at_centres_and_zero_on_drained_faces(rng):
    active = jnp.ones(SPEC.n_cells, bool).at[4].set(False)
    p = jnp.where(active, jnp.asarray(rng.uniform(1, 2, SPEC.n_cells)), 0.0)
    c = jnp.asarray(SPEC.cell_centres())
    np.testing.assert_allclose(sample_cell_field(SPEC, DRAINED, p, active, c), p, rtol=1e-13)
    # top wall drained: p = 0 on it; left wall impermeable: the even quadratic's wall value; right of cell 3
    # is empty cell 4
    pts = jnp.array([[0.75, 2.0], [0.0, 0.75], [1.999999, 0.25], [0.5, 0.75]])
    out = np.asarray(sample_cell_field(SPEC, DRAINED, p, active, pts))
    np.testing.assert_allclose(out[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(out[1], float(p[5] - (p[6] - p[5]) / 8), rtol=1e-12)  # zero gradient at the wall
    np.testing.assert_allclose(out[2], 0.0, atol=1e-5)
    np.testing.assert_allclose(out[3], 0.5 * float(p[5] + p[6]), rtol=1e-12)  # on the face of two cells: their mean


def test_sampling_honours_the_walls_for_smooth_fields():
    """Cell means of fields that satisfy the walls' conditions, read back at points: a quadratic with
    zero slope at the impermeable left and bottom walls exactly at those walls; a field vanishing
    linearly at the drained top, exactly between the last centres and the top; the cell value alone
    misses both by O(h^2) times the curvature."""
    active = jnp.ones(SPEC.n_cells, bool)
    h = SPEC.h
    j, i = np.divmod(np.arange(SPEC.n_cells), SPEC.nx)
    xc, yc = (i + 0.5) * h, (j + 0.5) * h

    def cell_mean_sq(c):  # the mean of s^2 over a cell centred at c
        return c**2 + h**2 / 12

    p = jnp.asarray(10.0 + 3.0 * cell_mean_sq(xc) + 2.0 * cell_mean_sq(yc))
    walls = jnp.array([[0.0, 0.25], [0.0, 1.25], [0.75, 0.0], [0.0, 0.0]])  # (at centres along the walls)
    got = np.asarray(sample_cell_field(SPEC, DRAINED, p, active, walls))
    w = np.asarray(walls)
    # the field's value there plus the cells' averaging, h^2 / 12 of each direction's curvature
    np.testing.assert_allclose(got, 10.0 + 3.0 * w[:, 0] ** 2 + 2.0 * w[:, 1] ** 2 + 5.0 * h**2 / 12, rtol=1e-12)
    assert abs(float(p[0]) - got[3]) > 0.1  # (the corner cell's own value is off)
    H = SPEC.ny * h
    lin = jnp.asarray(5.0 * (H - yc))
    top = jnp.array([[1.3, H], [1.3, H - 0.25 * h], [0.2, H - 0.5 * h]])
    np.testing.assert_allclose(np.asarray(sample_cell_field(SPEC, DRAINED, lin, active, top)),
                               5.0 * (H - np.asarray(top)[:, 1]), rtol=1e-12, atol=1e-12)


def test_sampling_reads_linear_fields_exactly_next_to_walls_and_drained_faces(rng):
    """Linear fields that meet the boundaries' conditions (zero normal slope at an impermeable wall, zero
    on a drained wall or on a face to an empty cell) are read exactly at random points up to those
    boundaries, not only at the cell centres."""
    spec = GridSpec(nx=6, ny=5, h=0.4, x0=0.0, y0=0.0)
    h, W, H = spec.h, 6 * 0.4, 5 * 0.4
    xc, yc = spec.cell_centres().T
    full = jnp.ones(spec.n_cells, bool)
    open_cols = jnp.asarray(xc < 4 * h)  # columns 4 and 5 empty: a drained face at x = 4 h

    def points(x0, x1, y0, y1, edges):
        return np.concatenate([np.stack([rng.uniform(x0, x1, 40), rng.uniform(y0, y1, 40)], axis=1), edges])

    cases = [  # (drained walls, active cells, field, points): impermeable sides, drained top
        ((False, False, False, True), full, lambda x, y: 4.0 * (H - y),
         points(0.0, W, h / 2, H, [[0.0, H], [0.0, 0.7], [W - 1e-9, 1.3], [1.1, H]])),
        # all walls impermeable, a drained face to the empty columns; the field constant along y up to the walls
        ((False, False, False, False), open_cols, lambda x, y: 3.0 * (4 * h - x),
         points(h / 2, 4 * h, 0.0, H, [[4 * h - 1e-9, 0.0], [0.9, 0.0], [0.9, H], [1.3, H - 1e-9]])),
        # along the impermeable bottom and top walls, the field varying along them
        ((False, False, False, False), full, lambda x, y: 2.0 + 5.0 * x,
         points(h / 2, W - h / 2, 0.0, H, [[0.5, 0.0], [1.7, H], [2.0, 0.0]])),
    ]
    for drained, active, field, pts in cases:
        p = jnp.where(active, jnp.asarray(field(xc, yc)), 0.0)  # (the cell means of a linear field)
        got = np.asarray(sample_cell_field(spec, drained, p, active, jnp.asarray(pts)))
        np.testing.assert_allclose(got, field(pts[:, 0], pts[:, 1]), rtol=1e-12, atol=1e-11)


def test_structured_G_equals_the_scatter_definition(rng):
    sys_, _, cn = _system(rng)
    p = rng.normal(size=SPEC.n_cells)
    ref = np.zeros((SPEC.n_nodes, 2))
    np.add.at(ref, np.asarray(cn).reshape(-1), (np.asarray(sys_.G_E) * p[:, None, None]).reshape(-1, 2))
    np.testing.assert_allclose(np.asarray(apply_G(SPEC, sys_.G_E, jnp.asarray(p))), ref, rtol=1e-13, atol=1e-15)


def _preconditioner_matrix(h, spec):
    from jmpm.solvers import multigrid as mg

    eye = jnp.eye(spec.n_cells)
    return np.asarray(jax.vmap(lambda e: mg.cycle(h, e.reshape(spec.ny, spec.nx)).reshape(-1))(eye)).T


def test_multigrid_stencil_equals_the_operator_and_the_cycle_is_spd(rng):
    from jmpm.solvers import multigrid as mg

    sys_, active, _ = _system(rng)
    st = mg.assemble_stencil(SPEC, sys_)
    x = jnp.asarray(rng.normal(size=SPEC.n_cells))
    np.testing.assert_allclose(mg.stencil_apply(st, x.reshape(SPEC.ny, SPEC.nx)).reshape(-1),
                               sys_.matvec(SPEC, x), rtol=1e-12, atol=1e-12 * float(jnp.max(jnp.abs(x))))
    h = mg.build(st, active.reshape(SPEC.ny, SPEC.nx), dense_max=4)
    assert h.n_levels >= 2
    P = _preconditioner_matrix(h, SPEC)
    np.testing.assert_allclose(P, P.T, atol=1e-12 * np.abs(P).max())
    assert np.linalg.eigvalsh(0.5 * (P + P.T)).min() > 0
    A = _dense(sys_)
    ev = np.linalg.eigvals(P @ A).real
    ev_j = np.linalg.eigvals(A / np.diag(A)[:, None]).real
    assert ev.max() / ev.min() < ev_j.max() / ev_j.min()  # better conditioned than Jacobi


@pytest.mark.parametrize("nx, ny", [(1, 6), (6, 1)])
def test_stencil_of_a_grid_one_cell_wide_equals_the_operator(rng, nx, ny):
    """`assemble_stencil` skips the offsets across a grid one cell wide or high."""
    from jmpm.solvers import multigrid as mg

    spec = GridSpec(nx=nx, ny=ny, h=0.5, x0=0.0, y0=0.0)
    x = np.concatenate([spec.cell_centres() + rng.uniform(-0.24, 0.24, (spec.n_cells, 2)) for _ in range(4)])
    vol = jnp.asarray(rng.uniform(0.03, 0.07, len(x)))
    cell, N, dN, _ = locate(spec, jnp.asarray(x))
    V = cell_sum(spec, cell, vol)
    sys_ = PressureSystem(G_E=gradient_operator(spec, cell, vol, dN),
                          minv_I=jnp.asarray(rng.uniform(0.5, 2.0, (spec.n_nodes, 2))), storage_over_dt=0.4 * V,
                          faces=transmissibilities(spec, V > 0, DRAINED, jnp.asarray(5.6e-6)), active_E=V > 0,
                          c=jnp.asarray(0.006))
    st = mg.assemble_stencil(spec, sys_)
    A = np.asarray(jax.vmap(lambda e: sys_.matvec(spec, e))(jnp.eye(spec.n_cells))).T
    A_st = np.asarray(jax.vmap(lambda e: mg.stencil_apply(st, e.reshape(ny, nx)).reshape(-1))(jnp.eye(spec.n_cells))).T
    assert np.abs(A).max() > 0 and np.count_nonzero(np.abs(A) > 1e-12 * np.abs(A).max()) >= 3 * spec.n_cells - 2
    np.testing.assert_allclose(A_st, A, rtol=1e-12, atol=1e-12 * np.abs(A).max())


def _uniform_system(spec, storage):
    """Two points per cell direction everywhere, lumped masses of a uniform body, roller sides."""
    from jmpm.solvers import multigrid as mg

    a = np.array([0.25, 0.75])
    sub = np.stack(np.meshgrid(a, a), -1).reshape(-1, 2)
    j, i = np.divmod(np.arange(spec.n_cells), spec.nx)
    x = ((np.stack([i, j], 1)[:, None, :] + sub[None]) * spec.h).reshape(-1, 2)
    vol = jnp.full(len(x), spec.h**2 / 4)
    cell, N, dN, _ = locate(spec, jnp.asarray(x))
    cn = jnp.asarray(spec.cell_nodes())
    m = jax.ops.segment_sum((1.5 * vol[:, None] * N).reshape(-1), cn[cell].reshape(-1), num_segments=spec.n_nodes)
    xy = spec.node_xy()
    free = np.ones((spec.n_nodes, 2))
    free[np.isclose(xy[:, 0], 0) | np.isclose(xy[:, 0], spec.nx * spec.h), 0] = 0
    free[np.isclose(xy[:, 1], 0), :] = 0
    V = cell_sum(spec, cell, vol)
    act = V > 0
    sys_ = PressureSystem(G_E=gradient_operator(spec, cell, vol, dN), minv_I=jnp.asarray(free) / m[:, None],
                          storage_over_dt=storage * V, faces=transmissibilities(spec, act, (False, False, False, True),
                                                                                 jnp.asarray(5.6e-6)),
                          active_E=act, c=jnp.asarray(0.005))
    return sys_, mg.assemble_stencil(spec, sys_), act


@pytest.mark.slow  # (multigrid = Jacobi answers and the SPD cycle stay in CI)
def test_multigrid_removes_the_checkerboard_near_null_mode():
    """Q1-P0: G maps the checkerboard pressure to zero on interior nodes, so with little storage A is
    nearly singular on it and Jacobi is badly conditioned; the two-vector coarse space fixes it."""
    from jmpm.solvers import multigrid as mg

    conds = []
    for n in (8, 16):
        spec = GridSpec(nx=n, ny=n, h=0.5, x0=0.0, y0=0.0)
        sys_, st, act = _uniform_system(spec, 1e-5)
        A = np.asarray(jax.vmap(lambda e, s=sys_, g=spec: s.matvec(g, e))(jnp.eye(spec.n_cells))).T
        j, i = np.divmod(np.arange(spec.n_cells), n)
        force = np.asarray(apply_G(spec, sys_.G_E, jnp.asarray((-1.0) ** (i + j)))).reshape(n + 1, n + 1, 2)
        np.testing.assert_allclose(force[1:-1, 1:-1], 0.0, atol=1e-14)  # no force on interior nodes
        d = np.diag(A)
        ev_j = np.linalg.eigvalsh(A / np.sqrt(np.outer(d, d)))
        P = _preconditioner_matrix(mg.build(st, act.reshape(n, n), dense_max=8), spec)
        ev = np.sort(np.linalg.eigvals(P @ A).real)
        conds.append((ev_j[-1] / ev_j[0], ev[-1] / ev[0]))
    (j8, m8), (j16, m16) = conds
    assert j16 > 3 * j8 and j16 > 300  # Jacobi: condition number grows like the cell count
    assert m8 < 8 and m16 < 8  # multigrid: bounded


def test_column_one_cell_wide_is_solved_exactly_by_the_tridiagonal_path(rng):
    from jmpm.solvers import multigrid as mg

    spec = GridSpec(nx=1, ny=12, h=0.5, x0=0.0, y0=0.0)
    sys_, st, act = _uniform_system(spec, 1e-5)
    h = mg.build(st, act.reshape(12, 1))
    assert h.tridiagonal and h.n_levels == 1
    A = np.asarray(jax.vmap(lambda e: sys_.matvec(spec, e))(jnp.eye(12))).T
    np.testing.assert_allclose(_preconditioner_matrix(h, spec) @ A, np.eye(12), atol=1e-10)
    b = jnp.asarray(rng.normal(size=12))
    p, _, ok, its = solve_pressure(spec, sys_, b, jnp.zeros(12), tol=1e-10, maxiter=50)
    assert bool(ok) and int(its) == 1
    np.testing.assert_allclose(np.asarray(p), np.linalg.solve(A, np.asarray(b)), rtol=1e-9)


def test_multigrid_preconditioned_solve_matches(rng):
    sys_, active, _ = _system(rng)
    A = _dense(sys_)
    b = jnp.where(active, jnp.asarray(rng.normal(size=SPEC.n_cells)), 0.0)
    p, rel, ok, _ = solve_pressure(SPEC, sys_, b, jnp.zeros_like(b), tol=1e-10, maxiter=100, preconditioner="multigrid")
    assert bool(ok)
    np.testing.assert_allclose(np.asarray(p), np.linalg.solve(A, np.asarray(b)), rtol=1e-7, atol=1e-9)


def test_cg_gradient_through_the_solve_matches_finite_differences(rng):
    """custom_linear_solve: d p / d(storage) through the implicit solve, against central differences."""
    sys_, active, _ = _system(rng)
    b = jnp.where(active, jnp.asarray(rng.normal(size=SPEC.n_cells)), 0.0)

    def f(scale):
        s = dataclasses.replace(sys_, storage_over_dt=sys_.storage_over_dt * scale)
        p, _, _, _ = solve_pressure(SPEC, s, b, jnp.zeros_like(b), tol=1e-12, maxiter=200)
        return jnp.sum(p**2)

    g = jax.grad(f)(1.0)
    eps = 1e-5
    fd = (f(1.0 + eps) - f(1.0 - eps)) / (2 * eps)
    np.testing.assert_allclose(float(g), float(fd), rtol=1e-5)


@pytest.mark.parametrize("grid", ["column", "small"])
def test_gradient_through_the_direct_solve_matches_finite_differences(rng, grid):
    """The direct paths (a column one cell wide: tridiagonal; a grid of at most multigrid_dense_max
    cells: a dense inverse) differentiate like CG: d/ds of a loss of p(storage s, rhs), forward and
    reverse, against central differences."""
    from jmpm.solvers import multigrid as mg

    if grid == "column":
        spec = GridSpec(nx=1, ny=12, h=0.5, x0=0.0, y0=0.0)
        sys_, _, active = _uniform_system(spec, 1e-5)
    else:
        spec = SPEC
        sys_, active, _ = _system(rng)
    assert mg.solves_directly(spec.ny, spec.nx, 48)
    b = jnp.where(active, jnp.asarray(rng.normal(size=spec.n_cells)), 0.0)
    w = jnp.asarray(rng.normal(size=spec.n_cells))

    def f(scale):
        s = dataclasses.replace(sys_, storage_over_dt=sys_.storage_over_dt * scale)
        p, _, ok, its = solve_pressure(spec, s, b * scale, jnp.zeros_like(b), tol=1e-12, maxiter=200)
        return jnp.vdot(w, p) + 0.5 * jnp.sum(p**2)

    eps = 1e-6
    fd = (f(1.0 + eps) - f(1.0 - eps)) / (2 * eps)
    np.testing.assert_allclose(float(jax.grad(f)(1.0)), float(fd), rtol=1e-6)
    np.testing.assert_allclose(float(jax.jvp(f, (1.0,), (1.0,))[1]), float(fd), rtol=1e-6)


def test_auto_preconditioner_choice():
    import jmpm
    from jmpm.problem.options import AUTO_MULTIGRID_CELLS
    from jmpm.solvers.pressure import auto_preconditioner

    assert auto_preconditioner(GridSpec(nx=1, ny=200, h=0.05, x0=0.0, y0=0.0)) == jmpm.Multigrid()  # direct, tridiagonal
    assert auto_preconditioner(GridSpec(nx=2, ny=21, h=0.5, x0=0.0, y0=0.0)) == jmpm.Multigrid()  # direct, one dense level
    assert auto_preconditioner(GridSpec(nx=40, ny=21, h=0.5, x0=0.0, y0=0.0)) == "jacobi"
    big = GridSpec(nx=80, ny=AUTO_MULTIGRID_CELLS // 80 + 1, h=0.25, x0=0.0, y0=0.0)
    assert auto_preconditioner(big) == jmpm.Multigrid()


@pytest.mark.parametrize("scale", [1.0, 1e-12, 1e9])
def test_adjoint_solve_meets_the_tolerance_whatever_the_cotangent_scale(rng, scale):
    """The gradient of w . p(rhs) through CG is A^-1 w (A symmetric) whatever w's size: the adjoint
    solve stops relative to its own right-hand side, not to the forward one's."""
    sys_, active, _ = _system(rng)
    A = _dense(sys_)
    rhs = jnp.asarray(rng.normal(size=SPEC.n_cells)) * active
    w = jnp.asarray(rng.normal(size=SPEC.n_cells)) * active * scale
    guess = jnp.asarray(rng.normal(size=SPEC.n_cells)) * active

    def loss(b):
        p, _, _, _ = solve_pressure(SPEC, sys_, b, jnp.zeros_like(b), 1e-10, 500, delta_guess_E=guess,
                                    preconditioner="jacobi")
        return jnp.vdot(w, p)

    g = np.asarray(jax.grad(loss)(rhs))
    exact = np.linalg.solve(A.T, np.asarray(w))
    np.testing.assert_allclose(g, exact, rtol=1e-7, atol=1e-7 * np.abs(exact).max())


def test_solves_directly_says_what_build_makes(rng):
    """The rule `solve_pressure` and the "auto" preconditioner read without building a hierarchy."""
    from jmpm.solvers import multigrid as mg

    sys_, active, _ = _system(rng)
    st = mg.assemble_stencil(SPEC, sys_)
    for dense_max in (4, 19, 20, 48):
        h = mg.build(st, active.reshape(SPEC.ny, SPEC.nx), dense_max=dense_max)
        assert mg.solves_directly(SPEC.ny, SPEC.nx, dense_max) == h.exact, dense_max
    column = jnp.ones((9, 6, 1))
    assert mg.build(column, jnp.ones((6, 1), bool), dense_max=2).exact and mg.solves_directly(6, 1, 2)


def test_a_face_to_a_sealed_empty_cell_is_an_impermeable_wall(rng):
    """An empty cell that an impermeable body fills (`sealed_E`) closes the face to it: a 3 x 4 block
    whose top row of cells is empty and sealed has the transmissibilities and the point readings of
    the 3 x 3 block below it with an impermeable top wall, where the same empty row unsealed is the
    drained free surface."""
    tall, short = GridSpec(nx=3, ny=4, h=0.5, x0=0.0, y0=0.0), GridSpec(nx=3, ny=3, h=0.5, x0=0.0, y0=0.0)
    active = np.ones(12, bool)
    active[9:] = False
    sealed = ~active
    drained = (True, False, False, False)  # a drained left wall, the rest impermeable
    k = rng.uniform(0.5, 2.0, 12)
    t_sealed = transmissibilities(tall, jnp.asarray(active), drained, jnp.asarray(k), sealed_E=jnp.asarray(sealed))
    t_short = transmissibilities(short, jnp.ones(9, bool), drained, jnp.asarray(k[:9]))
    t_open = transmissibilities(tall, jnp.asarray(active), drained, jnp.asarray(k))
    np.testing.assert_allclose(np.asarray(t_sealed.sink).reshape(4, 3)[:3], np.asarray(t_short.sink).reshape(3, 3), atol=1e-12)
    np.testing.assert_allclose(np.asarray(t_sealed.couple)[:, :3], np.asarray(t_short.couple), atol=1e-12)
    assert np.all(np.asarray(t_open.sink).reshape(4, 3)[2] > np.asarray(t_sealed.sink).reshape(4, 3)[2])
    p = rng.uniform(1.0, 3.0, 12)
    p[9:] = 0.0
    x = np.column_stack([rng.uniform(0.0, 1.5, 50), rng.uniform(0.0, 1.5, 50)])
    read_sealed = sample_cell_field(tall, drained, jnp.asarray(p), jnp.asarray(active), jnp.asarray(x),
                                    sealed_E=jnp.asarray(sealed))
    read_short = sample_cell_field(short, drained, jnp.asarray(p[:9]), jnp.ones(9, bool), jnp.asarray(x))
    np.testing.assert_allclose(np.asarray(read_sealed), np.asarray(read_short), atol=1e-12)
    top = x[:, 1] > 1.25  # the top half of the top soil cells: the open face pulls the reading to 0
    read_open = sample_cell_field(tall, drained, jnp.asarray(p), jnp.asarray(active), jnp.asarray(x))
    assert np.all(np.asarray(read_open)[top] < np.asarray(read_sealed)[top])
