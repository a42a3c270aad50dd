"""The implicit step's iterative path in JAX (``GMRES(preconditioner=Multigrid())``, issue 35's first
stage): its pieces against dense linear algebra, the same answers and gradients as the direct path, no
host callback in the compiled step, and GMRES iterations per Newton step that stay flat."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jmpm
from jmpm.discretisation import discretize
from jmpm.integrators import implicit
from jmpm.integrators.step import initial_state
from jmpm.solvers import krylov, stencil
from jmpm.solvers import multigrid as mg

ITERATIVE = jmpm.GMRES(preconditioner=jmpm.Multigrid())


def _with(scene, linear):
    return scene.replace(integrator=dataclasses.replace(scene.integrator, newton=jmpm.Newton(linear=linear)))


def _footing(cell_size=1.0, **kw):
    """strip_footing at `cell_size` (1 m: 724 unknowns, above the dense LU's 250), implicit, dt = 10 s."""
    return jmpm.scenes.strip_footing(cell_size=cell_size).replace(integrator="implicit", dt=10.0, **kw)


def _mohr_coulomb(scene, cohesion=10.0):
    return scene.replace(material=jmpm.MohrCoulomb(E=4350.0, nu=0.3, rho=1.5, cohesion=cohesion, friction_angle=20.0,
                                                   dilation_angle=0.0, k=5.52e-5))


def test_gmres_solves_a_nonsymmetric_system():
    rng = np.random.default_rng(0)
    n = 60
    A = np.eye(n) * 4 + rng.standard_normal((n, n)) / np.sqrt(n)
    b = rng.standard_normal(n)
    w = np.exp(rng.standard_normal(n))
    x, its, rel = krylov.gmres(lambda v: jnp.asarray(A) @ v, jnp.asarray(b), lambda r: r / 4.0, weight=jnp.asarray(w),
                               rtol=1e-12, restart=15, max_cycles=20)
    np.testing.assert_allclose(np.asarray(x), np.linalg.solve(A, b), rtol=1e-9, atol=1e-10)
    assert 15 < int(its) < 300 and float(rel) <= 1e-12  # restarted: more than one cycle


def test_tentative_basis_is_orthonormal_and_spans_the_near_null_space():
    Z = stencil.rigid_body_modes(4, 3, jnp.ones((4, 5, 2)).at[0, :, 1].set(0.0), jnp.float64)  # a held row
    B, Zc = mg.tentative_basis(Z)
    # Z = B Z_coarse on every node (the coarse values repeated over the aggregate)
    Zc_f = jnp.repeat(jnp.repeat(Zc, 2, axis=0), 2, axis=1)[:4, :5]
    np.testing.assert_allclose(np.asarray(jnp.einsum("jidc,jicm->jidm", B, Zc_f)), np.asarray(Z), atol=1e-12)
    Ba = np.asarray(mg._aggregates(B)).transpose(2, 3, 0, 1, 4, 5).reshape(2, 3, 8, 3)
    for a in Ba.reshape(-1, 8, 3):
        keep = np.linalg.norm(a, axis=0) > 0
        np.testing.assert_allclose(a[:, keep].T @ a[:, keep], np.eye(keep.sum()), atol=1e-12)


def _elastic_stencil(nx, ny, held_bottom):
    """The bilinear (Q1, 2 x 2 Gauss) plane-strain stiffness of an nx x ny grid of unit cells (E = 1, nu = 0.3),
    assembled densely with numpy (node-major dofs (j, i, component)), and the same matrix as a (9, ny + 1,
    nx + 1, 2, 2) block stencil; held_bottom: the bottom row's dofs held (identity rows and columns)."""
    E, nu = 1.0, 0.3
    Dm = E / ((1 + nu) * (1 - 2 * nu)) * np.array([[1 - nu, nu, 0], [nu, 1 - nu, 0], [0, 0, (1 - 2 * nu) / 2]])
    corners = [(0, 0), (0, 1), (1, 1), (1, 0)]  # (j, i) of the cell's nodes
    Ke = np.zeros((8, 8))
    for gy in (-1, 1):
        for gx in (-1, 1):
            xi, eta = gx / np.sqrt(3), gy / np.sqrt(3)
            dN = np.array([[(2 * i - 1) * (1 + (2 * j - 1) * eta) / 4, (2 * j - 1) * (1 + (2 * i - 1) * xi) / 4]
                           for j, i in corners]) * 2.0  # d/dx, d/dy for unit cells (dxi/dx = 2)
            Bm = np.zeros((3, 8))
            Bm[0, 0::2], Bm[1, 1::2], Bm[2, 0::2], Bm[2, 1::2] = dN[:, 0], dN[:, 1], dN[:, 1], dN[:, 0]
            Ke += Bm.T @ Dm @ Bm / 4.0
    n = 2 * (nx + 1) * (ny + 1)
    K = np.zeros((n, n))
    for cj in range(ny):
        for ci in range(nx):
            dofs = [2 * ((cj + j) * (nx + 1) + ci + i) + c for j, i in corners for c in (0, 1)]
            K[np.ix_(dofs, dofs)] += Ke
    if held_bottom:
        held = np.arange(2 * (nx + 1))
        K[held, :] = 0.0
        K[:, held] = 0.0
        K[held, held] = 1.0
    Kb = K.reshape(ny + 1, nx + 1, 2, ny + 1, nx + 1, 2)
    st = np.zeros((9, ny + 1, nx + 1, 2, 2))
    for o, (dy, dx) in enumerate(mg.offsets(1)):
        for j in range(ny + 1):
            for i in range(nx + 1):
                if 0 <= j + dy <= ny and 0 <= i + dx <= nx:
                    st[o, j, i] = Kb[j, i, :, j + dy, i + dx, :]
    return jnp.asarray(st), K


def _block_l1(K, d=2):
    """The node-block l1 diagonal of a dense matrix (numpy): the node's d x d block plus, on its diagonal,
    the row sums of |K| outside the block."""
    D = np.zeros_like(K)
    for a in range(0, K.shape[0], d):
        blk = slice(a, a + d)
        D[blk, blk] = K[blk, blk] + np.diag(np.abs(K[blk]).sum(axis=1) - np.abs(K[blk, blk]).sum(axis=1))
    return D


def test_block_l1_inverse_is_the_inverse_node_blocks():
    st, K = _elastic_stencil(4, 3, held_bottom=True)
    D = _block_l1(K)
    Dinv = np.asarray(mg.block_l1_inverse(st)).reshape(-1, 2, 2)
    for a, blk in enumerate(Dinv):
        np.testing.assert_allclose(blk, np.linalg.inv(D[2 * a:2 * a + 2, 2 * a:2 * a + 2]), rtol=1e-12)


def test_smoothed_prolongator_reproduces_rigid_body_modes():
    # with no held nodes K Z = 0, so P Z_coarse = (I - omega D^-1 K) B Z_coarse = Z exactly
    nx, ny = 5, 4
    st, K = _elastic_stencil(nx, ny, held_bottom=False)
    Z = stencil.rigid_body_modes(nx, ny, jnp.ones((ny + 1, nx + 1, 2)), jnp.float64)
    np.testing.assert_allclose(K @ np.asarray(Z).reshape(-1, 3), 0.0, atol=1e-12)  # the near-null space is null
    B, Zc = mg.tentative_basis(Z)
    dinv = mg.block_l1_inverse(st)
    omega = 4.0 / (3.0 * mg.spectral_radius(st, dinv))
    for m in range(3):
        PZ = mg._smoothed_prolong(st, B, dinv, omega, Zc[..., m])
        np.testing.assert_allclose(np.asarray(PZ), np.asarray(Z[..., m]), atol=1e-12)


def test_probed_galerkin_operator_is_the_dense_triple_product():
    # P^T K P of the smoothed prolongator, probed on stencils, against dense numpy matrices
    nx, ny = 7, 6
    st, K = _elastic_stencil(nx, ny, held_bottom=True)
    keep = np.ones((ny + 1, nx + 1, 2))
    keep[0] = 0.0
    B, _ = mg.tentative_basis(stencil.rigid_body_modes(nx, ny, jnp.asarray(keep), jnp.float64))
    Ny, Nx = (ny + 2) // 2, (nx + 2) // 2
    Pt = np.zeros((K.shape[0], Ny * Nx * 3))  # the tentative prolongator, dense
    Bn = np.asarray(B)
    for j in range(ny + 1):
        for i in range(nx + 1):
            for c in range(2):
                Pt[2 * (j * (nx + 1) + i) + c, 3 * ((j // 2) * Nx + i // 2) + np.arange(3)] = Bn[j, i, c]
    D = _block_l1(K)
    omega = 0.6
    P = (np.eye(K.shape[0]) - omega * np.linalg.solve(D, K)) @ Pt
    Ac = P.T @ K @ P
    unsupported = np.abs(Pt).sum(axis=0) == 0  # coarse unknowns without fine support: identity rows
    Ac[unsupported, unsupported] = 1.0
    coarse = mg.galerkin_probed(st, B, mg.block_l1_inverse(st), jnp.asarray(omega))
    assert mg.reach_of(coarse) == 2  # (3 r + 1) // 2 for the fine reach r = 1
    np.testing.assert_allclose(np.asarray(mg._dense(coarse)), Ac, atol=1e-12 * np.abs(Ac).max())


def _bilinear_dense(n_fine, n_coarse):
    """The 1-D linear interpolation from every other node (numpy, (n_fine, n_coarse))."""
    P = np.zeros((n_fine, n_coarse))
    for f in range(n_fine):
        if f % 2 == 0:
            P[f, f // 2] = 1.0
        else:
            P[f, f // 2] = P[f, f // 2 + 1] = 0.5
    return P


def test_bilinear_transfers_are_transposes_and_interpolate_linear_fields_exactly():
    rng = np.random.default_rng(3)
    for ny, nx in ((7, 8), (6, 5)):  # odd and even node counts per axis
        Ny, Nx = mg._coarse_count(ny), mg._coarse_count(nx)
        mask = jnp.asarray((rng.random((ny, nx, 2)) > 0.2).astype(float))
        e, r = (jnp.asarray(rng.standard_normal(shape)) for shape in ((Ny, Nx, 2), (ny, nx, 2)))
        lhs = float(jnp.sum(mg._bilinear_prolong(mask, e) * r))
        rhs = float(jnp.sum(e * mg._bilinear_restrict(mask, r, (Ny, Nx))))
        assert abs(lhs - rhs) < 1e-12 * abs(lhs), (lhs, rhs)
        J, I = np.meshgrid(np.arange(Ny), np.arange(Nx), indexing="ij")
        j, i = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
        coarse = jnp.asarray(np.stack([2.0 * J + 0.5 * I, 1.0 - I], axis=-1) * 2.0)  # at fine coordinates 2J, 2I
        fine = np.stack([2.0 * j + 0.5 * i, 2.0 - i], axis=-1)
        np.testing.assert_allclose(np.asarray(mg._bilinear_prolong(jnp.ones((ny, nx, 2)), coarse)), fine, atol=1e-12)


def test_geometric_galerkin_operator_is_the_dense_triple_product():
    # P^T K P of the bilinear prolongator with the held bottom row out, probed on stencils, against numpy
    nx, ny = 7, 6  # 8 x 7 nodes
    st, K = _elastic_stencil(nx, ny, held_bottom=True)
    keep = np.ones((ny + 1, nx + 1, 2))
    keep[0] = 0.0
    h = mg.build_geometric(st, jnp.asarray(keep), dense_max=1)
    Ny, Nx = mg._coarse_count(ny + 1), mg._coarse_count(nx + 1)
    P = np.kron(np.kron(_bilinear_dense(ny + 1, Ny), _bilinear_dense(nx + 1, Nx)), np.eye(2)) * keep.reshape(-1, 1)
    Ac = P.T @ K @ P
    unsupported = np.abs(P).sum(axis=0) == 0
    Ac[unsupported, unsupported] = 1.0
    assert mg.reach_of(h.stencils[1]) == 1 and h.stencils[1].shape[1:3] == (Ny, Nx)
    np.testing.assert_allclose(np.asarray(mg._dense(h.stencils[1])), Ac, atol=1e-12 * np.abs(Ac).max())


def test_geometric_cycle_keeps_the_iterations_flat_as_an_elastic_grid_is_refined():
    # a Q1 plane-strain stiffness on its bottom row, 8 ... 32 cells a side: GMRES with one geometric W-cycle
    # needs about as many iterations on every grid; with aggregation (rigid-body modes) they grow
    counts = {"geometric": [], "aggregation": []}
    for n in (8, 16, 32):
        st, K = _elastic_stencil(n, n, held_bottom=True)
        keep = np.ones((n + 1, n + 1, 2))
        keep[0] = 0.0
        keep = jnp.asarray(keep)
        b = jnp.asarray(np.random.default_rng(n).standard_normal(K.shape[0])) * keep.reshape(-1)
        for kind, h in (("geometric", mg.build_geometric(st, keep)),
                        ("aggregation", mg.build_aggregation(st, stencil.rigid_body_modes(n, n, keep, jnp.float64)))):
            def M(r, h=h, shape=(n + 1, n + 1, 2)):
                return mg.block_cycle(h, r.reshape(shape)).reshape(-1)

            Kj = jnp.asarray(K)
            x, its, rel = krylov.gmres(lambda v, Kj=Kj: Kj @ v, b, M, rtol=1e-8, restart=100, max_cycles=2)
            assert float(rel) <= 1e-8
            counts[kind].append(int(its))
    g, a = counts["geometric"], counts["aggregation"]
    assert max(g) <= 1.25 * min(g) and g[-1] < a[-1], counts


@pytest.mark.parametrize("degree", [2, 3])
def test_chebyshev_smoother_reduces_the_error_by_its_bound(degree):
    # on the generalised eigenvectors of (K, D) (numpy), D the block-l1 diagonal, the smoother multiplies the
    # error by the Chebyshev polynomial p(lambda) = T_k((theta - lambda) / delta) / T_k(theta / delta); on
    # [lmax / 4, lmax] the A-norm of a random error falls by at most 1 / T_k(theta / delta), and by nearly that
    nx, ny = 6, 5
    st, K = _elastic_stencil(nx, ny, held_bottom=True)
    free = np.ones(K.shape[0], bool)
    free[:2 * (nx + 1)] = False
    Kf, Df = K[np.ix_(free, free)], _block_l1(K)[np.ix_(free, free)]
    L = np.linalg.cholesky(Df)
    lam, W = np.linalg.eigh(np.linalg.solve(L, np.linalg.solve(L, Kf).T).T)
    V = np.linalg.solve(L.T, W)  # K v = lambda D v
    assert lam.max() <= 1.0 + 1e-12  # the block-l1 bound
    lmax = float(mg.spectral_radius(st, mg.block_l1_inverse(st)))
    assert lam.max() <= lmax <= min(1.0, 1.1 * lam.max() * 1.001)
    lmin = lmax / 4.0
    theta, delta = (lmax + lmin) / 2, (lmax - lmin) / 2
    T = np.polynomial.chebyshev.Chebyshev.basis(degree)
    p = T((theta - lam) / delta) / T(theta / delta)
    dinv = mg.block_l1_inverse(st)

    def smooth(e_free):
        e = np.zeros(K.shape[0])
        e[free] = e_free
        out = mg.chebyshev(lambda v: mg.block_apply(st, v), lambda v: mg._dscale(dinv, v), jnp.zeros((ny + 1, nx + 1, 2)),
                           jnp.asarray(e.reshape(ny + 1, nx + 1, 2)), lmin, lmax, degree)
        return np.asarray(out).reshape(-1)[free]

    for k in (0, len(lam) // 2, len(lam) - 1):  # eigenvectors: multiplied by p(lambda)
        np.testing.assert_allclose(smooth(V[:, k]), p[k] * V[:, k], atol=1e-10 * np.abs(V[:, k]).max())
    band = lam >= lmin
    e = V[:, band] @ np.random.default_rng(3).standard_normal(band.sum())
    bound = 1.0 / T(theta / delta)

    def a_norm(v):
        return np.sqrt(v @ Kf @ v)

    factor = a_norm(smooth(e)) / a_norm(e)
    assert 0.5 * bound < factor <= bound * (1 + 1e-9), (factor, bound)


@pytest.fixture(scope="module")
def footing_jacobian():
    """The compressed Jacobian of strip_footing (1 m cells) at its first step, its dense matrix and
    the block preconditioner."""
    scene = _with(_footing(t_end=10.0), ITERATIVE)
    model = discretize(scene)
    params = jmpm.Params().resolve(scene, jnp.float64)
    state = initial_state(params, model)
    _, cols, valid = implicit.model_pattern(model)
    seeds = implicit.model_pattern(model)[0]

    @jax.jit
    def get(state):
        setup = implicit._setup(params, model, state)
        keep = implicit.moving_unknowns(model, setup)
        x = implicit._unknowns_guess(model, state, setup) * keep + 1e-4 * keep
        _, lin = jax.linearize(lambda y: implicit._residual(params, model, state, setup, y)[0], x)
        vals = jnp.where(valid, implicit.coloured_products(lin, jnp.asarray(seeds, x.dtype)), 0.0)
        return vals, keep, implicit._structure(model.spec, setup)

    vals, keep, structure = get(state)
    n = vals.shape[1]
    J = np.zeros((n, n))
    np.add.at(J, (np.broadcast_to(np.arange(n), cols.shape).ravel(), cols.ravel()), np.asarray(vals).ravel())
    kp = np.asarray(keep)
    J = kp[:, None] * J * kp[None, :] + np.diag(1 - kp)  # the held rows and columns: the identity
    fac = jax.jit(lambda v: implicit._multigrid_matrix(model, v, keep, structure))(vals)
    return model, vals, cols, valid, J, fac


def test_stencils_are_the_compressed_jacobian(footing_jacobian):
    model, vals, cols, valid, J, fac = footing_jacobian
    spec = model.spec
    n2, n = 2 * spec.n_nodes, J.shape[0]
    rng = np.random.default_rng(1)
    v = rng.standard_normal(n)
    Jraw = np.zeros((n, n))
    np.add.at(Jraw, (np.broadcast_to(np.arange(n), cols.shape).ravel(), cols.ravel()), np.asarray(vals).ravel())
    np.testing.assert_allclose(np.asarray(stencil.compressed_matvec(vals, jnp.asarray(cols), jnp.asarray(v))),
                               Jraw @ v, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(np.asarray(stencil.compressed_rmatvec(vals, jnp.asarray(cols), jnp.asarray(v))),
                               Jraw.T @ v, rtol=1e-12, atol=1e-9)
    P = fac["mg"]
    K = P.u.stencils[0]
    u = v[:n2].reshape(spec.ny + 1, spec.nx + 1, 2)
    np.testing.assert_allclose(np.asarray(mg.block_apply(K, jnp.asarray(u))).ravel(), J[:n2, :n2] @ v[:n2],
                               rtol=1e-12, atol=1e-9 * np.abs(J).max())
    np.testing.assert_allclose(np.asarray(mg.block_apply_transpose(K, jnp.asarray(u))).ravel(), J[:n2, :n2].T @ v[:n2],
                               rtol=1e-12, atol=1e-9 * np.abs(J).max())
    # the approximate Schur complement: J_pp - J_pu diag(K)^-1 J_up on the solved cells, as a 9-point stencil
    d = np.diag(J)[:n2]
    S = J[n2:, n2:] - J[n2:, :n2] @ (J[:n2, n2:] / d[:, None])
    p = v[n2:]
    np.testing.assert_allclose(-np.asarray(mg.stencil_apply(P.p.stencils[0][..., 0, 0],
                                                            jnp.asarray(p.reshape(spec.ny, spec.nx)))).ravel(),
                               S @ p, rtol=1e-10, atol=1e-10 * np.abs(S).max())


def test_block_preconditioner_is_near_the_inverse(footing_jacobian):
    # GMRES on J with the block multigrid converges in a few tens of iterations where plain GMRES does not,
    # and the transposed preconditioner does the same for J^T (the adjoint's solves)
    model, vals, cols, valid, J, fac = footing_jacobian
    b = jnp.asarray(np.random.default_rng(2).standard_normal(J.shape[0]))
    w = fac["w"]
    Jj = jnp.asarray(J)
    counts = {}
    for label, A, M in (("J", Jj, lambda r: stencil.apply_saddle(fac["mg"], r)),
                        ("J^T", Jj.T, lambda r: stencil.apply_saddle(fac["mg"], r, transpose=True)),
                        ("none", Jj, None)):
        x, its, rel = krylov.gmres(lambda v, A=A: A @ v, b, M, weight=w, rtol=1e-8, restart=40, max_cycles=5)
        counts[label] = int(its)
        if M is not None:
            np.testing.assert_allclose(np.asarray(A @ x), np.asarray(b), atol=1e-6 * float(jnp.max(jnp.abs(b))) *
                                       float(jnp.max(1 / w)) / float(jnp.min(1 / w)))
    assert counts["J"] < 60 and counts["J^T"] < 60 and counts["none"] >= 200, counts


def _run(scene):
    return jmpm.simulate(jmpm.Params(), scene, throw=False)


@pytest.mark.parametrize("law", ["elastic", pytest.param("mohr_coulomb", marks=pytest.mark.slow)])  # CI time
def test_iterative_path_gives_the_direct_answers(law):
    # (30 s: the program of the permeability test below; Mohr-Coulomb with c = 4 kPa to 40 s, 20 kPa: plastic
    # under the footing's edge)
    scene = _footing(t_end=30.0)
    if law == "mohr_coulomb":
        scene = _mohr_coulomb(scene.replace(t_end=40.0), cohesion=4.0)
    direct, iterative = (_run(_with(scene, lin)) for lin in (jmpm.GMRES(), ITERATIVE))
    assert int(direct.status) == 0 and int(iterative.status) == 0
    assert int(iterative.final.newton["krylov"]) > 0  # the multigrid kind ran (above the dense LU's size)
    s = np.abs(np.asarray(direct.settlements)).max()
    np.testing.assert_allclose(np.asarray(iterative.settlements), np.asarray(direct.settlements), rtol=0, atol=1e-6 * s)
    p = np.abs(np.asarray(direct.final.p_E)).max()
    np.testing.assert_allclose(np.asarray(iterative.final.p_E), np.asarray(direct.final.p_E), rtol=0, atol=1e-5 * p)
    if law == "mohr_coulomb":  # a plastic case
        assert float(jnp.max(iterative.final.law["eq_plastic_strain"])) > 0


@pytest.mark.slow  # CI time: two bordered programs, about two minutes
def test_iterative_path_gives_the_direct_answers_under_force_control():
    # a rigid footing pushed by a force (its settlement increment an unknown of its own: the bordered system,
    # `jmpm.integrators.implicit.bordered_matrix`) in place of strip_footing's surface load
    scene = _footing(t_end=30.0).replace(loads=(), footings=(jmpm.RigidFooting(0.0, 2.0, force=jmpm.Ramp(100.0, 30.0)),))
    direct, iterative = (_run(_with(scene, lin)) for lin in (jmpm.GMRES(), ITERATIVE))
    assert int(direct.status) == 0 and int(iterative.status) == 0
    assert int(iterative.final.newton["krylov"]) > 0
    s = np.asarray(direct.footing_settlement[:, 0])
    assert np.abs(s).max() > 0
    np.testing.assert_allclose(np.asarray(iterative.footing_settlement[:, 0]), s, rtol=0, atol=1e-6 * np.abs(s).max())
    np.testing.assert_allclose(np.asarray(iterative.footing_force[:, 0]), np.asarray(direct.footing_force[:, 0]),
                               rtol=1e-6)


def _primitives(jaxpr, out):
    for eqn in jaxpr.eqns:
        out.add(eqn.primitive.name)
        for p in eqn.params.values():
            for sub in p if isinstance(p, (tuple, list)) else (p,):
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    _primitives(inner, out)
    return out


@pytest.mark.parametrize("linear, callback, water", [(ITERATIVE, False, True), (jmpm.GMRES(), True, True),
                                                     (ITERATIVE, False, False)])
def test_compiled_step_has_no_host_callback(linear, callback, water):
    # (dry: the multigrid kind's matrix for the displacements alone, which failed to trace)
    scene = _with(_footing(t_end=10.0, water=water), linear)
    model = discretize(scene)
    params = jmpm.Params().resolve(scene, jnp.float64)
    state = initial_state(params, model)
    closed = jax.make_jaxpr(lambda s: implicit.implicit_step(model.integrator, params, model, s))(state)
    names = _primitives(closed.jaxpr, set())
    assert any("callback" in n for n in names) == callback, sorted(n for n in names if "call" in n)


@pytest.mark.slow  # CI time: two reverse-mode programs, minutes to compile
def test_gradients_match_the_direct_path():
    scene = _footing(t_end=30.0, output_interval=10.0)

    def mean_settlement(E, lin):
        return jnp.mean(jmpm.simulate(jmpm.Params(E=E), _with(scene, lin)).settlements[:, 0])

    g_direct = jax.grad(mean_settlement)(4350.0, jmpm.GMRES())
    g_iter = jax.grad(mean_settlement)(4350.0, ITERATIVE)
    assert abs(float(g_iter) / float(g_direct) - 1) < 1e-6, (float(g_iter), float(g_direct))


def _krylov_per_newton(scene):
    r = _run(_with(scene, ITERATIVE))
    assert int(r.status) == 0
    newton = float(r.cg_iterations_per_step) * r.final.step
    return int(r.final.newton["krylov"]) / float(newton)


@pytest.mark.slow  # two grids, about a minute each to compile
def test_krylov_iterations_stay_flat_with_refinement():
    counts = [_krylov_per_newton(_footing(h, t_end=40.0)) for h in (1.0, 0.5)]
    assert max(counts) <= 1.5 * min(counts), counts


def test_krylov_iterations_stay_flat_with_the_permeability():
    # 1e-4 ... 1e-10 m/s at dt = 10 s: drained to undrained within a step (one compiled program: k is a parameter)
    scene = _with(_footing(t_end=30.0), ITERATIVE)
    counts = []
    for k in (1e-4, 1e-7, 1e-10):
        r = jmpm.simulate(jmpm.Params(k=k), scene, throw=False)
        assert int(r.status) == 0
        counts.append(int(r.final.newton["krylov"]) / (float(r.cg_iterations_per_step) * r.final.step))
    assert max(counts) <= 1.5 * min(counts), counts


@pytest.mark.slow  # CI time (two programs); the dry step's trace is in CI (test_compiled_step_has_no_host_callback)
def test_the_iterative_path_runs_a_dry_scene():
    """Without pore water the Newton system has no cell rows: the multigrid kind's matrix is built for
    the displacements alone (it failed to build, reshaping the empty cell part of its structure), and
    its answers are the direct path's."""
    scene = _footing(t_end=20.0, water=False)
    direct, iterative = (_run(_with(scene, lin)) for lin in (jmpm.GMRES(), ITERATIVE))
    assert int(direct.status) == 0 and int(iterative.status) == 0
    assert int(iterative.final.newton["krylov"]) > 0
    s = np.abs(np.asarray(direct.settlements)).max()
    assert s > 0
    np.testing.assert_allclose(np.asarray(iterative.settlements), np.asarray(direct.settlements), rtol=0, atol=1e-6 * s)
