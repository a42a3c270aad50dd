"""The Terzaghi series against classical values and an independent finite-difference solution."""

import numpy as np

from jmpm.analytic import Terzaghi
from jmpm.scene import Ramp, Step


def _fd_column(H, cv, B, load, t_end, nz=200, nt=20000):
    """Crank-Nicolson solution of dp/dt = cv p_zz + B dq/dt, p(0) = 0 drained, p_z(H) = 0."""
    dz = H / nz
    z = (np.arange(nz) + 1) * dz  # unknowns at z = dz .. H
    dt = t_end / nt
    main = np.full(nz, -2.0)
    A = np.diag(main) + np.diag(np.ones(nz - 1), 1) + np.diag(np.ones(nz - 1), -1)
    A[-1, -2] = 2.0  # mirror node below the impermeable bottom
    A *= cv / dz**2
    I = np.eye(nz)
    lhs, rhs = I - 0.5 * dt * A, I + 0.5 * dt * A
    p = np.zeros(nz)
    q_prev = load(0.0)
    p += B * q_prev  # jump at t = 0
    inv = np.linalg.inv(lhs)
    for n in range(nt):
        q_next = load((n + 1) * dt)
        p = inv @ (rhs @ p + B * (q_next - q_prev))
        q_prev = q_next
    return z, p


def test_classical_degree_of_consolidation():
    th = Terzaghi(H=10.0, M=16500.0, k=5.52e-5, load=Step(50.0))  # incompressible water
    assert abs(th.cv - 5.52e-5 * 16500.0 / 9.81) < 1e-12
    # U = 50% at Tv = 0.197 and 90% at Tv = 0.848 (textbook values)
    for Tv, U in ((0.197, 0.5), (0.848, 0.9)):
        t = Tv * th.H**2 / th.cv
        assert abs(th.degree_of_consolidation(t)[0] - U) < 2e-3
    assert abs(th.settlement(1e7)[0] - 50.0 * 10.0 / 16500.0) < 1e-12
    np.testing.assert_allclose(th.pressure([2.0, 5.0, 9.0], 1e-3)[0], 50.0, rtol=2e-3)


def test_ramp_with_compressible_water_matches_finite_differences():
    th = Terzaghi(H=10.0, M=16500.0, k=5.52e-5, load=Ramp(50.0, 1000.0), porosity=0.4, Kf=2.2e6)
    assert 0.99 < th.B < 1.0
    z, p_fd = _fd_column(th.H, th.cv, th.B, lambda t: th.q(t), 1500.0)
    p_series = th.pressure(z, 1500.0)[0]
    np.testing.assert_allclose(p_series, p_fd, atol=2e-3 * 50.0)
    s_fd = th.H / th.M * th.q(1500.0) - np.trapezoid(np.concatenate([[0.0], p_fd]), np.concatenate([[0.0], z])) / th.M
    np.testing.assert_allclose(th.settlement(1500.0)[0], s_fd, rtol=1e-3)
