"""Mohr-Coulomb return mapping, one material point at a time (plane strain).

References, all independent of the return mapping: the closest-point projection in the energy
norm onto all six Mohr-Coulomb planes, solved by a general constrained optimiser (associated
flow: the return mapping *is* that projection); closed-form plateau stresses and strain ratios
of strain-driven paths; the derivative of the closed-form strength.
"""

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize

import jmpm
from jmpm.laws.kinematics import lame
from jmpm.laws.mohr_coulomb import MohrCoulombLaw

E, NU = 1.0e4, 0.3


def params(cohesion=10.0, phi=30.0, psi=30.0, t=None):
    return SimpleNamespace(E=jnp.asarray(E), nu=jnp.asarray(NU), cohesion=jnp.asarray(cohesion),
                           friction_angle=jnp.asarray(phi), dilation_angle=jnp.asarray(psi),
                           tension_cutoff=None if t is None else jnp.asarray(t))


def principal_frame(sigma):
    """(values (3,), vectors (3, 3)) of a stored stress (xx, yy, xy, zz), by numpy."""
    s = np.array([[sigma[0], sigma[2], 0.0], [sigma[2], sigma[1], 0.0], [0.0, 0.0, sigma[3]]])
    return np.linalg.eigh(s)


def mc_planes(c, phi):
    """All six Mohr-Coulomb planes a . s <= r over unsorted principal stresses (tension positive)."""
    sp, cp = np.sin(np.radians(phi)), np.cos(np.radians(phi))
    rows = []
    for i in range(3):
        for j in range(3):
            if i != j:
                a = np.zeros(3)
                a[i], a[j] = 1 + sp, -(1 - sp)
                rows.append(a)
    return np.array(rows), np.full(6, 2 * c * cp)


def closest_point(s_trial, c, phi):
    """argmin (s - s_trial)^T D^-1 (s - s_trial) over the Mohr-Coulomb cone (SLSQP)."""
    lam, mu = lame(E, NU)
    D = lam * np.ones((3, 3)) + 2 * mu * np.eye(3)
    C = np.linalg.inv(D)
    A, r = mc_planes(c, phi)
    k = c + np.max(np.abs(s_trial))  # scale: unknowns and objective of order one
    y_tr = s_trial / k
    res = minimize(lambda y: (y - y_tr) @ (C * E) @ (y - y_tr), np.zeros(3), jac=lambda y: 2 * (C * E) @ (y - y_tr),
                   method="SLSQP", constraints=[{"type": "ineq", "fun": lambda y: r / k - A @ y, "jac": lambda y: -A}],
                   options={"ftol": 1e-13, "maxiter": 1000})
    assert res.success, res.message
    res.x = res.x * k
    return res.x


@pytest.mark.parametrize("phi", [0.0, 20.0, 35.0])
def test_associated_return_is_the_closest_point_projection(phi):
    """Random trial stresses (returns to the main plane, both edges and the apex): the returned
    principal stresses equal the energy-norm projection computed by a general optimiser, and
    the principal directions are the trial's."""
    c = 10.0
    law = MohrCoulombLaw()
    p = params(c, phi, phi)
    ret = jax.jit(lambda t: law.return_map(p, t)[0])
    rng = np.random.default_rng(7)
    kinds = set()
    for i in range(60):
        mean = rng.uniform(-150.0, 60.0) if i % 4 else rng.uniform(60.0, 200.0)  # every fourth: far in tension
        trial = rng.normal(0.0, 80.0 if i % 4 else 10.0, 4) + mean * np.array([1.0, 1.0, 0.0, 1.0])
        got = np.asarray(ret(jnp.asarray(trial)))
        s_tr, vec = principal_frame(trial)
        ref = closest_point(s_tr, c, phi)
        s_got = np.diag(vec.T @ np.array([[got[0], got[2], 0], [got[2], got[1], 0], [0, 0, got[3]]]) @ vec)
        off = vec.T @ np.array([[got[0], got[2], 0], [got[2], got[1], 0], [0, 0, got[3]]]) @ vec - np.diag(s_got)
        scale = c + np.max(np.abs(s_tr))
        assert np.max(np.abs(off)) < 1e-9 * scale  # coaxial with the trial
        assert np.max(np.abs(s_got - ref)) < 1e-6 * scale, (trial, s_got, ref)
        srt = np.sort(ref)
        A, r = mc_planes(c, phi)
        active = int(np.sum(A @ ref - r > -1e-7 * scale))
        kinds.add("elastic" if active == 0 else ("apex" if np.ptp(srt) < 1e-6 * scale else active))
    assert {1, 2} <= kinds and (phi == 0 or "apex" in kinds), kinds  # planes, edges and the apex are reached


def biaxial(law, p, p0, strain, n=200):
    """Strain-driven plane-strain compression in y from -p0 (isotropic), sigma_xx held at -p0 by
    Newton's method on the lateral strain of each increment (a fixed number of iterations: the
    response is piecewise linear, so they end exact).  Returns the stresses (n, 4), the lateral
    strain increments (n,), the axial increment and the final law state; traceable in p."""
    d_ax = -strain / n
    st0 = jax.tree.map(lambda a: a[0], law.init_state(p, 1, jnp.float64))
    sigma0 = jnp.stack([-p0, -p0, 0.0, -p0]) * jnp.ones_like(p.E)

    def increment(carry, _):
        st, sigma = carry

        def sxx(ex):
            return law.update(p, st, sigma, jnp.stack([jnp.stack([ex, 0.0 * ex]), jnp.stack([0.0 * ex, d_ax + 0.0 * ex])]), 0.0)[1][0]

        ex = jnp.zeros_like(p.E)
        for _ in range(6):
            ex = ex - (sxx(ex) + p0) / jax.grad(sxx)(ex)
        g = jnp.stack([jnp.stack([ex, 0.0 * ex]), jnp.stack([0.0 * ex, d_ax + 0.0 * ex])])
        st, sigma = law.update(p, st, sigma, g, 0.0)
        return (st, sigma), (sigma, ex)

    (st, _), (sig, lat) = jax.lax.scan(increment, (st0, sigma0), None, length=n)
    return sig, lat, d_ax, st


@pytest.mark.parametrize("c, phi, psi", [(10.0, 30.0, 30.0), (10.0, 30.0, 5.0), (20.0, 0.0, 0.0), (0.0, 35.0, 10.0)])
def test_drained_biaxial_plateau_and_dilatancy(c, phi, psi):
    """Axial stress at failure: sigma_3 = -(N p0 + 2 c sqrt(N)), N = (1 + sin phi)/(1 - sin phi)
    (the c cot(phi) form); at the plateau every strain increment is plastic and the lateral to
    axial strain ratio is -(1 + sin psi)/(1 - sin psi)."""
    p0 = 50.0
    law = MohrCoulombLaw()
    sig, lat, d_ax, st = biaxial(law, params(c, phi, psi), p0, strain=0.05)
    s = np.sin(np.radians(phi))
    N = (1 + s) / (1 - s)
    expected = -(N * p0 + 2 * c * np.sqrt(N))
    np.testing.assert_allclose(sig[-50:, 1], expected, rtol=1e-10)
    np.testing.assert_allclose(sig[-50:, 0], -p0, rtol=1e-9)
    sq = np.sin(np.radians(psi))
    np.testing.assert_allclose(lat[-50:] / d_ax, -(1 + sq) / (1 - sq), rtol=1e-8)
    assert float(st["eq_plastic_strain"]) > 0.01


def test_tension_cutoff_caps_the_major_principal_stress():
    """Uniaxial strain in tension with a cutoff t below the apex: sigma_xx stops at t, the other
    two at nu / (1 - nu) t (the flow is along x only)."""
    t = 5.0
    law = MohrCoulombLaw(cutoff=True)
    p = params(20.0, 30.0, 0.0, t)
    update = jax.jit(lambda st, s, g: law.update(p, st, s, g, 0.0))
    st = jax.tree.map(lambda a: a[0], law.init_state(p, 1, jnp.float64))
    sigma = jnp.zeros(4)
    for _ in range(100):
        st, sigma = update(st, sigma, jnp.array([[2e-5, 0.0], [0.0, 0.0]]))
    np.testing.assert_allclose(np.asarray(sigma), [t, NU / (1 - NU) * t, 0.0, NU / (1 - NU) * t], rtol=1e-10, atol=1e-12)


def test_hydrostatic_tension_returns_to_the_apex():
    """Any dilation angle, zero included (no plastic volume change: the apex return)."""
    for psi in (0.0, 10.0, 30.0):
        sigma = MohrCoulombLaw().return_map(params(10.0, 30.0, psi), jnp.array([200.0, 180.0, 5.0, 190.0]))[0]
        apex = 10 / np.tan(np.radians(30))
        np.testing.assert_allclose(np.asarray(sigma), [apex, apex, 0.0, apex], rtol=1e-12, atol=1e-12)


def test_strength_gradient_matches_the_closed_form():
    """d(axial stress at failure)/d(c, phi) by jax.grad through the strain-driven path (return
    mappings and the lateral Newton solves), against the derivative of -(N p0 + 2 c sqrt(N))."""
    p0, c, phi = 50.0, 10.0, 30.0
    law = MohrCoulombLaw()

    def failure_stress(c, phi):
        return biaxial(law, params(c, phi, 0.0), p0, 0.03, n=20)[0][-1, 1]

    s = np.sin(np.radians(phi))
    N = (1 + s) / (1 - s)
    dN_dphi = 2 * np.cos(np.radians(phi)) / (1 - s) ** 2 * np.pi / 180  # per degree
    expected = [-2 * np.sqrt(N), -(p0 + c / np.sqrt(N)) * dN_dphi]
    g = jax.grad(failure_stress, argnums=(0, 1))(jnp.asarray(c), jnp.asarray(phi))
    np.testing.assert_allclose([float(g[0]), float(g[1])], expected, rtol=1e-8)


def test_mohr_coulomb_material_values_are_checked():
    with pytest.raises(jmpm.ConfigError, match="dilation_angle"):
        jmpm.MohrCoulomb(friction_angle=20.0, dilation_angle=25.0)
    with pytest.raises(jmpm.ConfigError, match="no strength"):
        jmpm.MohrCoulomb(cohesion=0.0, friction_angle=0.0)
    with pytest.raises(jmpm.ConfigError, match="tension_cutoff"):
        jmpm.MohrCoulomb(tension_cutoff=-1.0)
    assert jmpm.MohrCoulomb(tension_cutoff=2.0).law == MohrCoulombLaw(cutoff=True)
