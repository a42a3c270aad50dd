import jax.numpy as jnp
import numpy as np

from jmpm.laws import kinematics as mat


def test_uniaxial_strain_gives_constrained_modulus():
    E, nu = 4350.0, 0.45
    d = mat.elastic_increment(E, nu, jnp.array([[0.0, 0.0], [0.0, -1e-3]]))
    M = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    K0 = nu / (1 - nu)
    np.testing.assert_allclose(d[1], -1e-3 * M, rtol=1e-13)
    np.testing.assert_allclose(d[0] / d[1], K0, rtol=1e-13)
    np.testing.assert_allclose(d[3], d[0], rtol=1e-13)  # plane strain: sigma_zz = sigma_xx here
    assert float(d[2]) == 0.0


def test_pure_shear_and_rigid_rotation():
    E, nu = 1000.0, 0.3
    G = E / (2 * (1 + nu))
    d = mat.elastic_increment(E, nu, jnp.array([[0.0, 1e-3], [1e-3, 0.0]]))
    np.testing.assert_allclose(d, [0.0, 0.0, 2 * G * 1e-3, 0.0], atol=1e-12)
    # a small rigid rotation changes no stress invariant (to second order in the angle)
    th = 1e-4
    rot = jnp.array([[0.0, -th], [th, 0.0]])
    assert np.allclose(mat.elastic_increment(E, nu, rot), 0.0)
    s = jnp.array([-10.0, -30.0, 5.0, -12.0])
    s2 = s + mat.jaumann_rotation(s, rot)
    np.testing.assert_allclose(s2[0] + s2[1], s[0] + s[1], atol=1e-12)
    det = lambda q: q[0] * q[1] - q[2] ** 2
    np.testing.assert_allclose(det(s2), det(s), rtol=1e-7)
