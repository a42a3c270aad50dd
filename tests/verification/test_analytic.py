"""The Terzaghi series against classical values and an independent finite-difference solution."""

import numpy as np

from jmpm.analysis.analytic import Terzaghi
from jmpm.problem.scene import Ramp, Step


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


def _gibson_stretch_fd(H, M, k, gamma_w, q, times, nz=400, nt=4000):
    """Independent large-strain solution in another variable: with incompressible water and grains
    the stretch lambda(Z, t) obeys d lambda/dt = d/dZ [c_v / lambda^2 d lambda/dZ], c_v = k M / gamma_w
    (from sigma' = M ln lambda = p - q), lambda = exp(-q / M) at the drained top, d lambda/dZ = 0 at
    the bottom, lambda = 1 after a step load (undrained).  Nodal finite differences, backward Euler
    on a geometric time grid, Picard iterations on the diffusivity."""
    from scipy.linalg import solve_banded

    cv = k * M / gamma_w
    Z = np.linspace(0.0, H, nz + 1)
    r = 1.0 / (Z[1] - Z[0]) ** 2
    lam_top = np.exp(-q / M)
    lam = np.ones(nz + 1)
    lam[0] = lam_top
    wanted, res, t_now = sorted(times), {}, 0.0
    for t_next in np.geomspace(1e-3, max(times), nt):
        dt, new = t_next - t_now, lam.copy()
        for _ in range(50):
            D = cv / (0.5 * (new[1:] + new[:-1])) ** 2 * dt * r  # per interval, times dt / dZ^2
            ab = np.zeros((3, nz + 1))  # banded rows: super, main, sub
            ab[1, 0] = 1.0  # the drained top: lambda = lam_top
            ab[1, 1:-1] = 1.0 + D[:-1] + D[1:]
            ab[0, 2:] = -D[1:]
            ab[2, :-2] = -D[:-1]
            ab[1, -1] = 1.0 + 2 * D[-1]  # impermeable bottom: mirror node
            ab[2, -2] = -2 * D[-1]
            rhs = lam.copy()
            rhs[0] = lam_top
            nxt = solve_banded((1, 1), ab, rhs)
            done = np.max(np.abs(nxt - new)) < 1e-14
            new = nxt
            if done:
                break
        lam, t_now = new, t_next
        while wanted and wanted[0] <= t_now * (1 + 1e-12):
            res[wanted.pop(0)] = H - np.trapezoid(lam, Z)
    return np.array([res[t] for t in times])


def test_large_strain_reference_matches_an_independent_solution_in_the_stretch():
    from jmpm.analysis.analytic import LargeStrainConsolidation

    H, M, k = 10.0, 1200.0, 5e-4  # a soft soil; q = 300 kPa gives 22% strain
    ref = LargeStrainConsolidation(H=H, M=M, k=k, load=Step(300.0), porosity=0.4, Kf=float("inf"))
    times = [100.0, 400.0, 1500.0]
    s_ref = ref.settlement(times)
    assert np.all(ref.error_estimate(times) < 1e-5 * ref.final_settlement())
    # the independent solution is first order in time: ~1e-4 from its time steps
    s_fd = _gibson_stretch_fd(H, M, k, 9.81, 300.0, times, nt=8000)
    np.testing.assert_allclose(s_ref, s_fd, rtol=5e-4)
    # drained end state: H (1 - exp(-q/M)), not the small-strain H q / M
    assert abs(ref.settlement(1e6)[0] / ref.final_settlement() - 1) < 1e-6
    assert ref.final_settlement() < H * 300.0 / M


def test_large_strain_reference_reduces_to_terzaghi_as_the_load_vanishes():
    from jmpm.analysis.analytic import LargeStrainConsolidation

    times = np.array([50.0, 200.0, 1000.0, 3000.0])
    diffs = []
    for q in (0.5, 5.0):  # q / M = 3e-5 and 3e-4
        kw = dict(H=10.0, M=16500.0, k=5.52e-5, load=Ramp(q, 1000.0), porosity=0.4, Kf=2.2e6)
        small, large = Terzaghi(**kw), LargeStrainConsolidation(**kw)
        rel = np.abs(large.settlement(times) / small.settlement(times) - 1)
        dp = np.abs(large.pressure([2.0, 6.0, 9.5], times) - small.pressure([2.0, 6.0, 9.5], times)) / q
        diffs.append((rel.max(), dp.max()))
    (s1, p1), (s2, p2) = diffs
    assert s1 < 1e-4 and p1 < 1e-4
    # the difference is a large-strain effect: it grows in proportion to q / M
    assert 5 < s2 / s1 < 20
