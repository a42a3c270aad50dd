"""The particle-grid transfers the solver's step uses (jmpm.transfer), against invariants and
analytic fields."""

import jax.numpy as jnp
import numpy as np
import pytest

from jmpm.kernels.grid import GridSpec, locate
from jmpm.kernels.transfer import (
    gather_values_and_gradients,
    mass_and_momentum_to_nodes,
    scatter_to_nodes,
    stress_force_rows,
)


def _particles(rng, spec, n=300):
    x = np.stack([rng.uniform(spec.x0, spec.x0 + spec.nx * spec.h, n),
                  rng.uniform(spec.y0, spec.y0 + spec.ny * spec.h, n)], 1)
    cell, N, dN, _ = locate(spec, jnp.asarray(x))
    return jnp.asarray(spec.cell_nodes())[cell], N, dN, x


def test_particle_to_grid_conserves_mass_and_momentum(rng):
    spec = GridSpec(nx=6, ny=4, h=0.25, x0=0.0, y0=0.0)
    nodes, N, dN, _ = _particles(rng, spec)
    mass = jnp.asarray(rng.uniform(0.1, 2.0, N.shape[0]))
    v = jnp.asarray(rng.normal(size=(N.shape[0], 2)))
    m_I, mv_I = mass_and_momentum_to_nodes(spec.n_nodes, nodes, N, mass, v)
    np.testing.assert_allclose(m_I.sum(), mass.sum(), rtol=1e-13)
    np.testing.assert_allclose(mv_I.sum(axis=0), (mass[:, None] * v).sum(axis=0), rtol=1e-12)
    assert np.all(np.asarray(m_I) >= 0)


def test_gather_is_exact_for_a_bilinear_field_and_its_gradient(rng):
    spec = GridSpec(nx=5, ny=3, h=0.5, x0=-1.0, y0=2.0)
    nodes, N, dN, x = _particles(rng, spec)
    xy = spec.node_xy()
    # a field the Q4 basis holds exactly: linear in x and y plus the bilinear xy term
    q_I = jnp.asarray(np.stack([1.0 + 2.0 * xy[:, 0] - 3.0 * xy[:, 1], 0.5 * xy[:, 0] * xy[:, 1]], axis=1))
    vals, grads = gather_values_and_gradients(nodes, N, dN, q_I)
    exact = np.stack([1.0 + 2.0 * x[:, 0] - 3.0 * x[:, 1], 0.5 * x[:, 0] * x[:, 1]], axis=1)
    np.testing.assert_allclose(vals, exact, atol=1e-12)
    np.testing.assert_allclose(grads[:, 0], np.broadcast_to([2.0, -3.0], (len(x), 2)), atol=1e-12)
    np.testing.assert_allclose(grads[:, 1], np.stack([0.5 * x[:, 1], 0.5 * x[:, 0]], axis=1), atol=1e-12)


def test_a_constant_stress_is_self_equilibrated_and_its_boundary_forces_are_the_traction(rng):
    spec = GridSpec(nx=6, ny=4, h=0.25, x0=0.0, y0=0.0)
    nodes, N, dN, _ = _particles(rng, spec)
    vol = jnp.asarray(rng.uniform(0.001, 0.01, N.shape[0]))
    sigma = jnp.broadcast_to(jnp.array([1.0, -2.0, 0.5, 0.3]), (N.shape[0], 4))  # (xx, yy, xy, zz)
    f = scatter_to_nodes(spec.n_nodes, nodes, stress_force_rows(vol, sigma, dN))
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12)  # internal forces sum to zero
    # one particle filling one cell exactly (the centre, V = h^2): -V sigma . grad N at the four corners
    h = spec.h
    c, N1, dN1, _ = locate(spec, jnp.array([[0.5 * h, 0.5 * h]]))
    rows = np.asarray(stress_force_rows(jnp.array([h * h]), sigma[:1], dN1))[0]
    s = np.array([[1.0, 0.5], [0.5, -2.0]])
    expected = -h * h * np.einsum("ij,kj->ki", s, np.asarray(dN1[0]))
    np.testing.assert_allclose(rows, expected, atol=1e-14)


def _supports(rng, kind, n=400):
    """A GIMP or linear support of points spread over a grid, stretched and sheared, some in the last
    cells and at the grid's edges (where the window reaches past the last node)."""
    from jmpm.kernels.shape import support

    spec = GridSpec(nx=7, ny=5, h=0.5, x0=-1.0, y0=0.5)
    lo, hi = np.array([spec.x0, spec.y0]), np.array([spec.x0 + spec.nx * spec.h, spec.y0 + spec.ny * spec.h])
    x = rng.uniform(lo, hi, (n, 2))
    x[:20] = np.clip(x[:20], None, hi - 1e-3)  # hugging the top and right edges
    x[:10, 0] = hi[0] - 0.01
    x[10:20, 1] = hi[1] - 0.01
    F = np.eye(2)[None] + rng.uniform(-0.3, 0.3, (n, 2, 2))
    vol0 = np.full(n, (0.5 * spec.h) ** 2)
    vol = vol0 * np.linalg.det(F)
    return spec, support(kind, spec, jnp.asarray(x), jnp.asarray(F), jnp.asarray(vol0), jnp.asarray(vol))


@pytest.mark.parametrize("kind", ["gimp", "linear"])
def test_windowed_transfers_equal_the_per_node_sums_and_so_do_their_transposes(rng, kind):
    """The step's windowed scatters and gathers (one window of the point's n x n nodes, weights as
    per-axis factors) against the flat per-(point, node) sums built from the same support, forward and
    transposed (reverse mode)."""
    import jax

    from jmpm.kernels.transfer import (
        cells_at_pieces,
        gather_from_nodes,
        gather_gradient,
        internal_force,
        interpolate,
        interpolate_gradient,
        interpolate_with_gradient,
        mass_and_momentum,
        pieces_to_cells,
    )
    from jmpm.solvers.pressure import cell_sum

    spec, sup = _supports(rng, kind)
    n = sup.frac.shape[0]
    np.testing.assert_allclose(np.asarray(sup.N.sum(axis=1)), 1.0, atol=1e-13)
    mass, vol = jnp.asarray(rng.uniform(0.5, 2.0, n)), jnp.asarray(rng.uniform(0.01, 0.1, n))
    v = jnp.asarray(rng.normal(size=(n, 2)))
    sigma = jnp.asarray(rng.normal(size=(n, 4)))
    body = jnp.asarray(rng.normal(size=n))
    m, mv, floor = mass_and_momentum(spec, sup, mass, v)
    m0, mv0, floor0 = mass_and_momentum_to_nodes(spec.n_nodes, sup.nodes, sup.N, mass, v, sup.share)
    for a, b in ((m, m0), (mv, mv0), (floor, floor0)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    f = internal_force(spec, sup, vol, sigma, body)
    f0 = scatter_to_nodes(spec.n_nodes, sup.nodes, stress_force_rows(vol, sigma, sup.dN))
    f0 = f0.at[:, 1].add(scatter_to_nodes(spec.n_nodes, sup.nodes, sup.N * body[:, None]))
    np.testing.assert_allclose(f, f0, rtol=1e-12, atol=1e-13)
    q = jnp.asarray(rng.normal(size=(spec.n_nodes, 3)))
    vals, grads = interpolate_with_gradient(spec, sup, q)
    np.testing.assert_allclose(vals, gather_from_nodes(sup.nodes, sup.N, q), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(interpolate(spec, sup, q), vals, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(grads, gather_gradient(sup.nodes, sup.dN, q), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(interpolate_gradient(spec, sup, q), grads, rtol=1e-13, atol=1e-13)
    rows = sup.frac[:, :, None] * jnp.asarray(rng.normal(size=(n, sup.n_pieces, 2)))  # (a piece past the edge: f = 0)
    np.testing.assert_allclose(pieces_to_cells(spec, sup, rows),
                               cell_sum(spec, sup.cell.reshape(-1), rows.reshape(-1, 2)), rtol=1e-12, atol=1e-13)
    p_E = jnp.asarray(rng.normal(size=spec.n_cells))
    np.testing.assert_allclose(sup.frac * cells_at_pieces(spec, sup, p_E), sup.frac * p_E[sup.cell], rtol=0, atol=0)
    # transposes: the vector-Jacobian products of the gathers are the scatters of the flat form
    ct_v, ct_g = jnp.asarray(rng.normal(size=(n, 3))), jnp.asarray(rng.normal(size=(n, 3, 2)))
    (dq,) = jax.vjp(lambda q: interpolate_with_gradient(spec, sup, q), q)[1]((ct_v, ct_g))
    (dq0,) = jax.vjp(lambda q: (gather_from_nodes(sup.nodes, sup.N, q), gather_gradient(sup.nodes, sup.dN, q)), q)[1](
        (ct_v, ct_g))
    np.testing.assert_allclose(dq, dq0, rtol=1e-12, atol=1e-12)
    (dsig,) = jax.vjp(lambda s: internal_force(spec, sup, vol, s), sigma)[1](q[:, :2])
    (dsig0,) = jax.vjp(lambda s: scatter_to_nodes(spec.n_nodes, sup.nodes, stress_force_rows(vol, s, sup.dN)), sigma)[1](
        q[:, :2])
    np.testing.assert_allclose(dsig, dsig0, rtol=1e-12, atol=1e-12)


def test_xla_option_is_set_by_tune_only_where_it_can_take_effect():
    """`import jmpm` changes no XLA option; `jmpm.xla.tune()` adds the YNNPACK option before JAX
    starts, not when opted out, nor over the user's own setting, nor after JAX's back ends started
    (it would be ignored); the command line calls it."""
    import os
    import subprocess
    import sys

    code = ("import os, sys\n"
            "import jmpm\n"
            "flags = os.environ.get('XLA_FLAGS', '')\n"
            "if sys.argv[1] == 'started':\n    import jax; jax.numpy.ones(2).block_until_ready()\n"
            "if sys.argv[1] != 'import':\n    jmpm.xla.tune()\n"
            "print(jmpm.xla.tuned()[0], flags == os.environ.get('XLA_FLAGS', ''), os.environ.get('XLA_FLAGS', ''))")

    def run(case, **env):
        base = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JMPM_XLA_TUNING")}
        out = subprocess.run([sys.executable, "-c", code, case], env=dict(base, JAX_PLATFORMS="cpu", **env),
                             capture_output=True, text=True, check=True).stdout.split()
        return out[0] == "True", out[1] == "True", " ".join(out[2:])

    from jmpm.xla import FLAG, _jaxlib_knows_flag

    known = _jaxlib_knows_flag()
    assert run("import") == (False, True, "")  # the import alone: nothing changed
    assert run("fresh") == (known, not known, FLAG if known else "")
    assert run("fresh", JMPM_XLA_TUNING="0") == (False, True, "")
    assert run("fresh", XLA_FLAGS=FLAG) == (False, True, FLAG)  # the user's own, not repeated
    assert run("started") == (False, True, "")


def test_x64_switch_is_on_by_default_and_can_be_opted_out():
    """`import jmpm` turns on JAX's x64 mode unless JMPM_X64=0; without it float64 runs are refused
    with a message and float32 runs work."""
    import os
    import subprocess
    import sys

    code = ("import jax, jmpm\n"
            "print(jax.config.jax_enable_x64)\n"
            "scene = jmpm.scenes.seed_column(cell_size=2.0, t_end=2.0, output_interval=1.0)\n"
            "try:\n    jmpm.simulate(jmpm.Params(), scene)\n"
            "except jmpm.ConfigError as e:\n    print('refused', 'JMPM_X64' in str(e) or 'x64' in str(e))\n"
            "r = jmpm.simulate(jmpm.Params(), scene, dtype='float32')\n"
            "print(r.precision)")
    base = {k: v for k, v in os.environ.items() if k != "JMPM_X64"}
    on = subprocess.run([sys.executable, "-c", code], env=dict(base, JAX_PLATFORMS="cpu"), capture_output=True, text=True,
                        check=True).stdout.split()
    off = subprocess.run([sys.executable, "-c", code], env=dict(base, JAX_PLATFORMS="cpu", JMPM_X64="0"),
                         capture_output=True, text=True, check=True).stdout.split()
    assert on == ["True", "float32"]
    assert off == ["False", "refused", "True", "float32"]


@pytest.mark.parametrize("axis", [0, 1, -1])
def test_parts_and_small_sum_are_slices_and_sums_in_every_mode(rng, axis):
    """`jmpm.kernels.fusion.parts` and `small_sum` (written-out additions, differentiated as the reduction)
    equal indexing and jnp.sum, and so do their jvp and vjp."""
    import jax

    from jmpm.kernels.fusion import matrix_parts, parts, small_sum

    a = jnp.asarray(rng.normal(size=(5, 3, 4)))
    da = jnp.asarray(rng.normal(size=a.shape))
    for k, q in enumerate(parts(a, axis)):
        np.testing.assert_array_equal(q, jnp.take(a, k, axis=axis))
    np.testing.assert_array_equal(jnp.stack(matrix_parts(a[:, :2, :2]), -1), a[:, :2, :2].reshape(5, 4))
    np.testing.assert_allclose(small_sum(a, axis), jnp.sum(a, axis=axis), rtol=1e-15)
    y, dy = jax.jvp(lambda x: small_sum(x, axis), (a,), (da,))
    np.testing.assert_allclose(dy, jnp.sum(da, axis=axis), rtol=1e-14)
    w = jnp.asarray(rng.normal(size=y.shape))
    g = jax.grad(lambda x: jnp.vdot(w, small_sum(x ** 2, axis)))(a)
    np.testing.assert_allclose(g, 2 * a * jnp.expand_dims(w, axis), rtol=1e-14)
    c = jnp.asarray(rng.normal(size=a.shape))  # the vjp of parts: the cotangents put back in place
    g = jax.grad(lambda x: sum(jnp.vdot(c_k, q) for c_k, q in zip(parts(c, axis), parts(x, axis))))(a)
    np.testing.assert_array_equal(g, c)
